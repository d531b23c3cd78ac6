"""API tests run against real databases (a fresh SQLite file and a fresh PostgreSQL
database, both migrated with `upgrade_head`) and a real LocalArtifactStore in tmp_path.
Requests commit, so each test makes its own users and counts only their rows."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from services.api.app import create_app
from services.queue_contract import RecordingDispatcher
from services.settings import Settings
from services.storage import LocalArtifactStore
from tests.scratch_db import BACKENDS, Backend, migrated_database
from tests.services.api.factory import Account, Api

MAX_UPLOAD_BYTES = 64 * 1024


@pytest.fixture(scope="session", params=BACKENDS)
def database_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    backend: Backend = request.param
    with migrated_database(backend, directory=tmp_path_factory.mktemp("db")) as url:
        yield url


@pytest.fixture
def settings(tmp_path: Path, database_url: str) -> Settings:
    return Settings(
        environment="test",
        data_dir=tmp_path / "data",
        database_url=database_url,
        artifacts_dir=tmp_path / "store",
        max_upload_bytes=MAX_UPLOAD_BYTES,
        secret_key="test-secret-not-default",
    )


@pytest.fixture
def store(settings: Settings) -> LocalArtifactStore:
    return LocalArtifactStore.from_settings(settings)


@pytest.fixture
def dispatcher() -> RecordingDispatcher:
    return RecordingDispatcher()


@pytest.fixture
def client(
    settings: Settings, store: LocalArtifactStore, dispatcher: RecordingDispatcher
) -> Iterator[TestClient]:
    app = create_app(settings, store=store, dispatcher=dispatcher)
    with TestClient(app) as test_client:
        yield test_client


@pytest.fixture
def api(client: TestClient, database_url: str) -> Api:
    return Api(client, database_url)


@pytest.fixture
def alice(api: Api) -> Account:
    return api.account()


@pytest.fixture
def bob(api: Api) -> Account:
    return api.account()
