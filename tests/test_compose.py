"""docker-compose.yml cannot run here (no Docker engine), so check that what it runs is real:
every command resolves to code in this repository, and every variable is a setting."""

from pathlib import Path

import pytest
import yaml

from services.settings import Settings, get_settings
from services.worker.queues import Queue

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]


def _env(name: str) -> dict[str, str]:
    env = dict(SERVICES[name]["environment"])
    env["MARKERFLOW_SECRET_KEY"] = "compose-tests-key-0123456789abcdef"  # from the operator
    return env


def test_the_services_of_the_design() -> None:
    assert {"api", "worker-pose", "worker-cpu", "redis", "postgres", "migrate"} <= set(SERVICES)
    for name in ("api", "worker-pose", "worker-cpu", "migrate"):
        assert "artifacts:/data" in SERVICES[name]["volumes"]
    assert SERVICES["migrate"]["command"] == ["alembic", "upgrade", "head"]
    assert (ROOT / "alembic.ini").is_file()


def test_every_variable_is_a_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    fields = {f"MARKERFLOW_{name.upper()}" for name in Settings.model_fields}
    env = _env("api")
    assert set(env) <= fields
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    get_settings.cache_clear()
    try:
        settings = get_settings()
        assert settings.environment == "production"
        assert settings.database_url.startswith("postgresql+psycopg://")
        assert settings.broker_url.startswith("redis://")
    finally:
        get_settings.cache_clear()


def test_worker_queues_exist() -> None:
    queues = {q.value for q in Queue}
    for name, queue in (("worker-pose", "pose"), ("worker-cpu", "cpu")):
        cmd = SERVICES[name]["command"]
        assert cmd[:4] == ["celery", "-A", "services.worker.app", "worker"]
        assert cmd[cmd.index("-Q") + 1] == queue and queue in queues


def test_api_factory_builds_the_app_with_celery(monkeypatch: pytest.MonkeyPatch) -> None:
    cmd = SERVICES["api"]["command"]
    assert cmd[:3] == ["uvicorn", "--factory", "services.composition:create_production_app"]
    for key, value in _env("api").items():
        monkeypatch.setenv(key, value)
    get_settings.cache_clear()
    try:
        from services.composition import create_production_app
        from services.worker.celery_dispatcher import CeleryDispatcher

        app = create_production_app()
        assert isinstance(app.state.dispatcher, CeleryDispatcher)
    finally:
        get_settings.cache_clear()
