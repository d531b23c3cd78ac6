"""Service settings, read from `MARKERFLOW_*` environment variables.

Paths and URLs left unset are derived from `data_dir`, so one variable moves a whole
embedded install (SQLite database, SQLite broker, artifacts) somewhere else.
"""

from __future__ import annotations

import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, PositiveInt, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_SECRET = "changethis"
DEFAULT_DATA_DIR = Path("./.markerflow")
GIB = 1024**3

Environment = Literal["local", "test", "staging", "production"]


class Settings(BaseSettings):
    """Every knob the API, worker and CLI share. Build it through `get_settings()`."""

    model_config = SettingsConfigDict(env_prefix="MARKERFLOW_", extra="ignore", frozen=True)

    environment: Environment = "local"
    data_dir: Path = DEFAULT_DATA_DIR
    # Empty means "derive from data_dir"; filled in by _derive_paths.
    database_url: str = ""
    artifacts_dir: Path = Path()
    redis_url: str | None = None
    max_upload_bytes: PositiveInt = 2 * GIB
    #: Largest JSON request body (413 above it); a calibration of 64 cameras is ~40 kB.
    max_json_bytes: PositiveInt = 1024**2
    #: Deepest nesting of objects and arrays in a JSON body (413 deeper).
    max_json_depth: PositiveInt = 32
    #: Wrong tokens one client address may send per minute before it gets 429.
    auth_failures_per_minute: PositiveInt = 30
    #: Pose model for runs that name none: "auto" (the registered ONNX model), a model name,
    #: or "stub" (the colored-disk detector, for servers fed synthetic test sessions).
    default_pose: str = "auto"
    #: Processes a worker's IK step uses (pipeline.opensim.ik_chunks); none: one per core. With a
    #: worker --concurrency above 1, give cores / concurrency.
    ik_workers: PositiveInt | None = None
    secret_key: SecretStr = Field(default=SecretStr(DEFAULT_SECRET))

    @model_validator(mode="before")
    @classmethod
    def _derive_paths(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        data_dir = Path(data.get("data_dir") or DEFAULT_DATA_DIR).expanduser().resolve()
        data["data_dir"] = data_dir
        if not data.get("database_url"):
            data["database_url"] = f"sqlite:///{data_dir / 'markerflow.db'}"
        if not data.get("artifacts_dir"):
            data["artifacts_dir"] = data_dir / "artifacts"
        if not data.get("redis_url"):
            data["redis_url"] = None
        return data

    @field_validator("artifacts_dir")
    @classmethod
    def _absolute_artifacts_dir(cls, value: Path) -> Path:
        return value.expanduser().resolve()

    @model_validator(mode="after")
    def _refuse_default_secret(self) -> Settings:
        secret = self.secret_key.get_secret_value().strip()
        if secret and secret != DEFAULT_SECRET:
            return self
        message = (
            "MARKERFLOW_SECRET_KEY is empty or still the default "
            f"{DEFAULT_SECRET!r}; set it to a long random value, e.g. the output of "
            "`python -c 'import secrets; print(secrets.token_urlsafe(32))'`"
        )
        if self.environment == "production":
            raise ValueError(message)
        if self.environment != "test":
            warnings.warn(message, stacklevel=2)
        return self

    @property
    def embedded(self) -> bool:
        """True when no Redis is configured: broker and results live in SQLite files."""
        return self.redis_url is None

    @property
    def broker_url(self) -> str:
        # kombu's SQLAlchemy transport needs no server, only a file.
        if self.redis_url is not None:
            return self.redis_url
        return f"sqla+sqlite:///{self.data_dir / 'broker.db'}"

    @property
    def result_backend(self) -> str:
        # A separate file from the broker so the two never contend for SQLite's write lock.
        if self.redis_url is not None:
            return self.redis_url
        return f"db+sqlite:///{self.data_dir / 'results.db'}"

    def ensure_dirs(self) -> None:
        """Create data_dir and artifacts_dir (the SQLite files' parents) if missing."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.artifacts_dir.mkdir(parents=True, exist_ok=True)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings; tests call `get_settings.cache_clear()` after changing env."""
    return Settings()
