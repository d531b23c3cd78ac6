from __future__ import annotations

import pytest
from sqlalchemy import select, text

from services.db.accounts import create_user, get_user_by_email
from services.db.engine import (
    dispose_engines,
    get_engine,
    make_engine,
    normalize_url,
    session_scope,
)


@pytest.mark.parametrize(
    "url",
    ["postgres://u@h/db", "postgresql://u@h/db", "postgresql+psycopg2://u@h/db"],
)
def test_postgres_urls_use_psycopg3(url: str) -> None:
    assert normalize_url(url).drivername == "postgresql+psycopg"


def test_sqlite_connections_get_wal_and_foreign_keys(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'nested' / 'x.db'}")
    try:
        with engine.connect() as conn:
            assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
            assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
    finally:
        engine.dispose()
    assert (tmp_path / "nested" / "x.db").exists()


def test_migration_engine_turns_foreign_keys_off(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'x.db'}", sqlite_foreign_keys=False)
    try:
        with engine.connect() as conn:
            assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 0
    finally:
        engine.dispose()


def test_session_scope_commits_or_rolls_back(database_url: str) -> None:
    with session_scope(database_url) as db:
        create_user(db, email="scope-commit@example.org")
    with pytest.raises(RuntimeError), session_scope(database_url) as db:
        create_user(db, email="scope-rollback@example.org")
        raise RuntimeError("boom")

    with session_scope(database_url) as db:
        assert get_user_by_email(db, "scope-commit@example.org") is not None
        assert get_user_by_email(db, "scope-rollback@example.org") is None
        # expire_on_commit=False: loaded objects stay usable after the block.
        user = get_user_by_email(db, "scope-commit@example.org")
    assert user.email == "scope-commit@example.org"
    assert get_engine(database_url) is get_engine(database_url)
    dispose_engines(database_url)
    with session_scope(database_url) as db:
        assert db.scalar(select(text("1"))) == 1


def test_a_pooled_connection_the_server_dropped_is_replaced(
    database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """No pre-ping at every checkout: an idle connection is pinged, and a dead one replaced."""
    if not database_url.startswith("postgresql"):
        pytest.skip("SQLite has no server to drop a connection")
    from services.db import engine as engine_module

    monkeypatch.setattr(engine_module, "PING_IDLE_S", 0.0)
    engine = make_engine(database_url, pool_size=1, max_overflow=0)
    try:
        with engine.connect() as conn:
            pid = conn.execute(text("SELECT pg_backend_pid()")).scalar()
        admin = make_engine(database_url)
        try:
            with admin.connect() as conn:
                conn.execute(text("SELECT pg_terminate_backend(:pid)"), {"pid": pid})
        finally:
            admin.dispose()
        with engine.connect() as conn:  # the pooled one is dead: pinged, dropped, replaced
            assert conn.execute(text("SELECT pg_backend_pid()")).scalar() != pid
    finally:
        engine.dispose()
