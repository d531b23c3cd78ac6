"""Engines and sessions. SQLite for the embedded install, PostgreSQL (psycopg 3) for servers."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event, exc
from sqlalchemy.engine import URL, make_url
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

from services.settings import get_settings

SQLITE_BUSY_TIMEOUT_S = 30

# Keyed by URL; one engine (and pool) per database per process.
_lock = threading.Lock()
_engines: dict[str, Engine] = {}
_sessionmakers: dict[tuple[str, bool], sessionmaker[Session]] = {}
_read_engines: dict[str, Engine] = {}

#: A pooled server connection idle this long is pinged before it is handed out, so one that a
#: restarted server or a firewall dropped is replaced rather than failing a request. Busier
#: connections are not: `pool_pre_ping` pinged at every checkout, a round trip per request.
PING_IDLE_S = 1.0


def normalize_url(url: str | URL) -> URL:
    """Pin PostgreSQL URLs to psycopg 3, whatever driver (or none) they name."""
    parsed = make_url(url)
    if parsed.drivername in {"postgres", "postgresql", "postgresql+psycopg2"}:
        parsed = parsed.set(drivername="postgresql+psycopg")
    return parsed


# The API lets 32 requests use the database at once (services.api.db_gate); the pool keeps
# that many connections open, since each overflow connection is opened and closed per use.
POOL_SIZE = 32
POOL_OVERFLOW = 8


def _is_memory(url: URL) -> bool:
    return url.database in (None, "", ":memory:")


def make_engine(url: str | URL, *, sqlite_foreign_keys: bool = True, **kwargs: Any) -> Engine:
    """A new engine for `url`. Migrations pass `sqlite_foreign_keys=False`: SQLite's batch
    mode rebuilds tables, and with foreign keys on, dropping the old table cascades."""
    parsed = normalize_url(url)
    if not _is_memory(parsed):
        kwargs.setdefault("pool_size", POOL_SIZE)
        kwargs.setdefault("max_overflow", POOL_OVERFLOW)
    if parsed.get_backend_name() != "sqlite":
        engine = create_engine(parsed, **kwargs)
        _ping_when_idle(engine)
        return engine

    connect_args = {"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_S}
    if _is_memory(parsed):
        kwargs.setdefault("poolclass", StaticPool)
    else:
        Path(parsed.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(parsed, connect_args=connect_args, **kwargs)

    @event.listens_for(engine, "connect")
    def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        try:
            # WAL lets the API read while a worker writes; foreign keys are off by default.
            if not _is_memory(parsed):
                cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute(f"PRAGMA foreign_keys={'ON' if sqlite_foreign_keys else 'OFF'}")
        finally:
            cursor.close()

    return engine


def _ping_when_idle(engine: Engine) -> None:
    @event.listens_for(engine, "checkin")
    def _checked_in(_dbapi_connection: Any, record: Any) -> None:
        record.info["checked_in_at"] = time.monotonic()

    @event.listens_for(engine, "checkout")
    def _checked_out(dbapi_connection: Any, record: Any, _proxy: Any) -> None:
        checked_in_at = record.info.pop("checked_in_at", None)
        if checked_in_at is None or time.monotonic() - checked_in_at < PING_IDLE_S:
            return  # just connected, or in use a moment ago
        try:
            alive = engine.dialect.do_ping(dbapi_connection)
            dbapi_connection.rollback()  # the ping's SELECT opened a transaction
        except engine.dialect.loaded_dbapi.Error as err:
            if not engine.dialect.is_disconnect(err, dbapi_connection, None):
                raise
            alive = False
        if not alive:  # the pool discards this connection and checks out another
            raise exc.DisconnectionError("pooled connection was closed by the server")


def get_engine(url: str | None = None) -> Engine:
    """The process-wide engine for `url` (default: settings.database_url)."""
    key = url or get_settings().database_url
    with _lock:
        engine = _engines.get(key)
        if engine is None:
            engine = _engines[key] = make_engine(key)
            # expire_on_commit=False: objects stay readable after session_scope commits.
            _sessionmakers[key, False] = sessionmaker(bind=engine, expire_on_commit=False)
            reads = _read_engines[key] = _autocommit(engine)
            _sessionmakers[key, True] = sessionmaker(bind=reads, expire_on_commit=False)
    return engine


def get_read_engine(url: str | None = None) -> Engine:
    """`url`'s engine (same pool) in autocommit, for connections that only read."""
    key = url or get_settings().database_url
    engine = _read_engines.get(key)  # once a request: no lock when cached
    if engine is None:
        get_engine(key)
        engine = _read_engines[key]
    return engine


def _autocommit(engine: Engine) -> Engine:
    """The engine (same pool) in autocommit where that saves round trips: each PostgreSQL
    transaction costs a BEGIN and a COMMIT/ROLLBACK, while SQLite's driver opens none for reads
    anyway (and switching its isolation level back costs a statement per checkin)."""
    if engine.dialect.name == "sqlite":
        return engine
    return engine.execution_options(isolation_level="AUTOCOMMIT")


def get_sessionmaker(url: str | None = None, *, autocommit: bool = False) -> sessionmaker[Session]:
    """Sessions on `url`'s engine. `autocommit=True`: each statement commits on its own (no
    transaction to begin or end), for requests that only read, or write one row at a time."""
    key = url or get_settings().database_url
    maker = _sessionmakers.get((key, autocommit))  # once a request: no lock when cached
    if maker is None:
        get_engine(key)
        maker = _sessionmakers[key, autocommit]
    return maker


@contextmanager
def session_scope(url: str | None = None) -> Iterator[Session]:
    """A session that commits when the block ends and rolls back if it raises.

    The CRUD functions only flush; this (or the caller's own commit) makes them durable.
    """
    session = get_sessionmaker(url)()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def dispose_engines(url: str | None = None) -> None:
    """Close pooled connections and forget the cached engine for `url`, or every cached
    engine when `url` is None (tests, forked workers)."""
    with _lock:
        keys = list(_engines) if url is None else [url]
        for key in keys:
            engine = _engines.pop(key, None)
            if engine is not None:
                engine.dispose()
            _sessionmakers.pop((key, False), None)
            _sessionmakers.pop((key, True), None)
            _read_engines.pop(key, None)
