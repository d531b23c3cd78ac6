"""Every test here runs twice: on a fresh SQLite file and on a fresh PostgreSQL database,
both built by `alembic upgrade head`. Tests flush but do not commit, and each test's
session is rolled back, so one migrated database serves a whole backend."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import pytest
from sqlalchemy.orm import Session

from services.db.accounts import create_user
from services.db.engine import make_engine
from services.db.tables import User
from tests.scratch_db import BACKENDS, Backend, migrated_database


@pytest.fixture(scope="session", params=BACKENDS)
def database_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    backend: Backend = request.param
    with migrated_database(backend, directory=tmp_path_factory.mktemp("db")) as url:
        yield url


@pytest.fixture
def db(database_url: str) -> Iterator[Session]:
    engine = make_engine(database_url)
    session = Session(engine, expire_on_commit=False)
    try:
        yield session
    finally:
        session.rollback()
        session.close()
        engine.dispose()


def _user(db: Session) -> User:
    return create_user(db, email=f"user-{uuid.uuid4().hex[:12]}@example.org")


@pytest.fixture
def owner(db: Session) -> User:
    return _user(db)


@pytest.fixture
def stranger(db: Session) -> User:
    return _user(db)
