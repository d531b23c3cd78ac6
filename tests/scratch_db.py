"""Throwaway databases for tests and experiments: a fresh SQLite file or PostgreSQL database.

Each is named `markerflow_test_<uuid>` and dropped on exit, so runs never share state.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

import psycopg
import pytest
from psycopg import sql
from sqlalchemy.engine import make_url

from services.db.engine import dispose_engines
from services.db.migrate import upgrade_head

Backend = Literal["sqlite", "postgresql"]
#: Database tests run on both: SQLite always, PostgreSQL as an integration test.
BACKENDS = [
    pytest.param("sqlite", id="sqlite"),
    pytest.param("postgresql", id="postgresql", marks=pytest.mark.integration),
]

# A database that already exists on the server, used only to CREATE/DROP scratch ones;
# MARKERFLOW_TEST_POSTGRES_URL overrides it.
DEFAULT_POSTGRES_ADMIN_URL = "postgresql://postgres@127.0.0.1:5432/test"


@contextmanager
def scratch_database(
    backend: Backend, *, directory: Path, admin_url: str | None = None
) -> Iterator[str]:
    """Yield the SQLAlchemy URL of an empty database, removed when the block ends."""
    admin_url = admin_url or os.environ.get(
        "MARKERFLOW_TEST_POSTGRES_URL", DEFAULT_POSTGRES_ADMIN_URL
    )
    name = f"markerflow_test_{uuid.uuid4().hex}"
    if backend == "sqlite":
        path = Path(directory) / f"{name}.db"
        url = f"sqlite:///{path}"
        try:
            yield url
        finally:
            dispose_engines(url)
            for suffix in ("", "-wal", "-shm"):
                Path(f"{path}{suffix}").unlink(missing_ok=True)
        return

    admin = make_url(admin_url).set(drivername="postgresql")
    libpq_url = admin.render_as_string(hide_password=False)
    with psycopg.connect(libpq_url, autocommit=True) as conn:
        conn.execute(sql.SQL("CREATE DATABASE {}").format(sql.Identifier(name)))
    url = admin.set(drivername="postgresql+psycopg", database=name).render_as_string(
        hide_password=False
    )
    try:
        yield url
    finally:
        dispose_engines(url)
        with psycopg.connect(libpq_url, autocommit=True) as conn:
            conn.execute(
                sql.SQL("DROP DATABASE IF EXISTS {} WITH (FORCE)").format(sql.Identifier(name))
            )


@contextmanager
def migrated_database(backend: Backend, *, directory: Path) -> Iterator[str]:
    """A scratch database (see scratch_database) built by `upgrade_head`."""
    with scratch_database(backend, directory=directory) as url:
        upgrade_head(url)
        yield url
