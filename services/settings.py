"""Service settings, read from `MARKERFLOW_*` environment variables.

Paths and URLs left unset are derived from `data_dir`, so one variable moves a whole
embedded install (SQLite database, SQLite broker, artifacts) somewhere else.
"""

from __future__ import annotations

import os
import secrets
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from pydantic import PositiveInt, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

#: The old built-in default: anyone could sign video links with it, so it is refused.
DEFAULT_SECRET = "changethis"
#: Placeholders a forger tries first; a key equal to one of them (any case) is refused.
GUESSABLE_SECRETS = frozenset(
    {DEFAULT_SECRET, "changeme", "change-me", "secret", "secret_key", "password", "markerflow"}
)
MIN_SECRET_CHARS = 16
#: Where a key made on first start is kept, inside data_dir (mode 600).
SECRET_FILE = "secret_key"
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
    #: Largest request body but an upload's, counted before authentication (413 above it);
    #: a calibration of 64 cameras is ~40 kB.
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
    #: Signs the dashboard's video links. Unset: a random key made on first use and kept in
    #: data_dir/secret_key (mode 600); required in production, where processes share no disk.
    secret_key: SecretStr | None = None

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
    def _refuse_guessable_secret(self) -> Settings:
        fix = (
            "set MARKERFLOW_SECRET_KEY to a long random value, e.g. the output of "
            "`python -c 'import secrets; print(secrets.token_urlsafe(32))'`"
        )
        if self.secret_key is None or not self.secret_key.get_secret_value().strip():
            if self.environment == "production":
                raise ValueError(f"MARKERFLOW_SECRET_KEY is required in production; {fix}")
            object.__setattr__(self, "secret_key", None)  # blank means unset: kept file
            return self
        if (why := weak_secret(self.secret_key.get_secret_value())) is not None:
            raise ValueError(f"MARKERFLOW_SECRET_KEY {why}; {fix}, or unset it")
        return self

    def signing_key(self) -> bytes:
        """The key that signs video links: MARKERFLOW_SECRET_KEY, or the one kept in
        data_dir/secret_key, made (random, mode 600) the first time it is needed."""
        if self.secret_key is not None:
            return self.secret_key.get_secret_value().encode()
        return kept_secret(self.data_dir / SECRET_FILE)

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


def weak_secret(value: str) -> str | None:
    """Why `value` is too guessable to sign links with, or None."""
    stripped = value.strip()
    if stripped.lower() in GUESSABLE_SECRETS:
        return "is a well-known placeholder (anyone could forge video links with it)"
    if len(stripped) < MIN_SECRET_CHARS:
        return f"is shorter than {MIN_SECRET_CHARS} characters"
    if len(set(stripped)) < 4:
        return "repeats too few characters to be secret"
    return None


_kept_lock = threading.Lock()


def kept_secret(path: Path) -> bytes:
    """The key kept in `path`, made on first use: random, written mode 600 (never readable by
    others, even for an instant), and re-tightened when someone loosened its mode."""
    with _kept_lock:
        try:
            value = path.read_bytes().strip()
        except FileNotFoundError:
            path.parent.mkdir(parents=True, exist_ok=True)
            value = secrets.token_urlsafe(32).encode()
            # Written whole under a private name, then linked into place: a second process
            # starting at the same moment either wins the link or reads a complete key.
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "wb") as out:
                out.write(value + b"\n")
            try:
                os.link(tmp, path)
            except FileExistsError:
                value = path.read_bytes().strip()
            finally:
                tmp.unlink()
            return value
        if path.stat().st_mode & 0o077:
            path.chmod(0o600)
        if len(value) < MIN_SECRET_CHARS:
            raise ValueError(
                f"{path} holds a key shorter than {MIN_SECRET_CHARS} characters; delete the "
                "file (a new one is made) or set MARKERFLOW_SECRET_KEY"
            )
        return value


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings; tests call `get_settings.cache_clear()` after changing env."""
    return Settings()
