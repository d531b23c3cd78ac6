from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from pydantic import ValidationError

from services.settings import DEFAULT_SECRET, Settings, get_settings

ENV_VARS = (
    "ENVIRONMENT",
    "DATA_DIR",
    "DATABASE_URL",
    "REDIS_URL",
    "ARTIFACTS_DIR",
    "MAX_UPLOAD_BYTES",
    "SECRET_KEY",
)


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    for name in ENV_VARS:
        monkeypatch.delenv(f"MARKERFLOW_{name}", raising=False)
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", "test")
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def test_defaults_derive_from_data_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    settings = get_settings()
    data_dir = (tmp_path / ".markerflow").resolve()

    assert settings.data_dir == data_dir
    assert settings.database_url == f"sqlite:///{data_dir / 'markerflow.db'}"
    assert settings.artifacts_dir == data_dir / "artifacts"
    assert settings.max_upload_bytes == 2 * 1024**3
    assert settings.embedded
    assert settings.broker_url == f"sqla+sqlite:///{data_dir / 'broker.db'}"
    assert settings.result_backend == f"db+sqlite:///{data_dir / 'results.db'}"


def test_env_overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARKERFLOW_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MARKERFLOW_MAX_UPLOAD_BYTES", "1048576")
    settings = get_settings()
    assert settings.database_url == f"sqlite:///{tmp_path / 'data' / 'markerflow.db'}"
    assert settings.artifacts_dir == tmp_path / "data" / "artifacts"
    assert settings.max_upload_bytes == 1048576

    monkeypatch.setenv("MARKERFLOW_DATABASE_URL", "postgresql+psycopg://mf@db/markerflow")
    monkeypatch.setenv("MARKERFLOW_ARTIFACTS_DIR", str(tmp_path / "blobs"))
    monkeypatch.setenv("MARKERFLOW_REDIS_URL", "redis://127.0.0.1:6379/0")
    assert get_settings() is settings  # cached until cleared
    get_settings.cache_clear()
    settings = get_settings()
    assert settings.database_url == "postgresql+psycopg://mf@db/markerflow"
    assert settings.artifacts_dir == tmp_path / "blobs"
    assert not settings.embedded
    assert settings.broker_url == settings.result_backend == "redis://127.0.0.1:6379/0"


def test_empty_redis_url_means_embedded(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARKERFLOW_REDIS_URL", "")
    assert get_settings().embedded


@pytest.mark.parametrize("value", ["0", "-1", "lots"])
def test_bad_upload_limit_is_refused(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("MARKERFLOW_MAX_UPLOAD_BYTES", value)
    with pytest.raises(ValidationError, match="max_upload_bytes"):
        get_settings()


@pytest.mark.parametrize("secret", [None, "", "   ", DEFAULT_SECRET])
def test_production_refuses_default_or_empty_secret(
    monkeypatch: pytest.MonkeyPatch, secret: str | None
) -> None:
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", "production")
    if secret is not None:
        monkeypatch.setenv("MARKERFLOW_SECRET_KEY", secret)
    with pytest.raises(ValidationError, match="MARKERFLOW_SECRET_KEY"):
        get_settings()


def test_production_accepts_a_real_secret(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", "production")
    monkeypatch.setenv("MARKERFLOW_SECRET_KEY", "s3cr3t-" + "x" * 40)
    settings = get_settings()
    assert settings.secret_key.get_secret_value().startswith("s3cr3t-")
    assert "s3cr3t" not in repr(settings)


@pytest.mark.parametrize("environment", ["local", "test", "staging"])
@pytest.mark.parametrize("secret", [DEFAULT_SECRET, "CHANGEME", "short-key", "a" * 40])
def test_guessable_secret_is_refused_everywhere(
    monkeypatch: pytest.MonkeyPatch, environment: str, secret: str
) -> None:
    monkeypatch.setenv("MARKERFLOW_ENVIRONMENT", environment)
    monkeypatch.setenv("MARKERFLOW_SECRET_KEY", secret)
    with pytest.raises(ValidationError, match="MARKERFLOW_SECRET_KEY .*unset it"):
        get_settings()


def test_ensure_dirs(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "d")
    settings.ensure_dirs()
    assert settings.artifacts_dir.is_dir()
