"""A `markerflow serve` to break on purpose: started in a scratch data dir (optionally on a
private Redis, or with the artifacts on a small tmpfs), with the processes to kill at hand.
Used by `markerflow bench faults` and the fault tests in tests/e2e."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from pipeline.parallel import pid_alive
from services.client import Client
from services.db import accounts
from services.db.engine import session_scope
from services.processes import LoggedProcess, die_with_parent, free_port
from services.settings import Settings

SECRET = "faults-bench-secret-not-the-default"
ROOT = Path(__file__).resolve().parents[1]
EXTRA_ENV = {
    "MARKERFLOW_SECRET_KEY": SECRET,
    "MARKERFLOW_ENVIRONMENT": "test",
    "MARKERFLOW_DEFAULT_POSE": "stub",
    "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
    "MARKERFLOW_WORKER_SQLITE_POLLING_INTERVAL_S": "0.1",
}


def wait_for(check: Callable[[], bool], timeout_s: float, what: str) -> float:
    """Seconds until `check()` held; TimeoutError naming `what` after `timeout_s`."""
    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        if check():
            return time.monotonic() - start
        time.sleep(0.1)
    raise TimeoutError(f"{what} did not happen within {timeout_s} s")


class PrivateRedis:
    """A redis-server of our own (append-only, as production's), to restart at will; its
    files in `directory`, so what was queued survives a restart. `fsync_always`: every write
    on disk before Redis answers, so not even the last second's is lost to a kill."""

    def __init__(self, directory: Path, *, fsync_always: bool = False) -> None:
        self.directory = directory
        self.fsync_always = fsync_always
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        binary = shutil.which("redis-server") or "/usr/bin/redis-server"
        cmd = [binary, "--port", str(self.port), "--bind", "127.0.0.1"]
        cmd += ["--dir", str(self.directory), "--appendonly", "yes", "--save", ""]
        if self.fsync_always:
            cmd += ["--appendfsync", "always"]
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=die_with_parent,  # no redis-server outlives a killed bench or test
        )
        client = self._client()
        try:
            wait_for(lambda: _pings(client), 20, "the private redis-server")
        finally:
            client.close()

    def _client(self) -> Any:
        import redis

        return redis.Redis.from_url(self.url, socket_connect_timeout=0.5)

    def shutdown(self) -> None:
        """Stop it as an operator would (SHUTDOWN: it writes its files and exits)."""
        import redis

        client = self._client()
        try:
            client.shutdown()
        except redis.ConnectionError:
            pass  # already gone
        finally:
            client.close()
        assert self.proc is not None
        self.proc.wait(timeout=20)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=20)


def _pings(client: Any) -> bool:
    try:
        return bool(client.ping())
    except Exception:  # noqa: BLE001 (any redis error means "not yet")
        return False


@dataclass
class ServeStack:
    tmp: Path
    redis_url: str | None = None
    artifacts_dir: Path | None = None
    port: int = field(default_factory=free_port)
    serve: LoggedProcess | None = None
    _token: str | None = None

    @property
    def data_dir(self) -> Path:
        return self.tmp / "data"

    @property
    def settings(self) -> Settings:
        return Settings(
            data_dir=self.data_dir,
            artifacts_dir=self.artifacts_dir or self.data_dir / "artifacts",
            redis_url=self.redis_url,
            environment="test",
            secret_key=SECRET,
        )

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 120.0) -> float:
        """Start serve; seconds until /health answers."""
        self.tmp.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, **EXTRA_ENV, "MARKERFLOW_DATA_DIR": str(self.data_dir)}
        for var in ("MARKERFLOW_REDIS_URL", "MARKERFLOW_DATABASE_URL", "MARKERFLOW_ARTIFACTS_DIR"):
            env.pop(var, None)
        if self.redis_url:
            env["MARKERFLOW_REDIS_URL"] = self.redis_url
        if self.artifacts_dir:
            env["MARKERFLOW_ARTIFACTS_DIR"] = str(self.artifacts_dir)
        cmd = [sys.executable, "-c", "from services.cli.main import app; app()"]
        self.serve = LoggedProcess(
            [*cmd, "serve", "--port", str(self.port)], env, self.tmp / "serve.log", cwd=ROOT
        )
        return wait_for(self.healthy, timeout_s, "markerflow serve")

    def healthy(self) -> bool:
        if self.serve is not None:
            self.serve.check_alive("markerflow serve")
        try:
            return httpx.get(f"{self.base_url}/api/v1/health", timeout=2.0).status_code == 200
        except httpx.HTTPError:
            return False

    def health(self) -> dict[str, Any]:
        return httpx.get(f"{self.base_url}/api/v1/health", timeout=5.0).json()

    def stop(self) -> None:
        if self.serve is not None:
            self.serve.stop(signal.SIGINT, grace_s=40.0)
            self.serve = None

    def kill_serve(self) -> None:
        """kill -9 of serve alone (its worker is told to die with it)."""
        assert self.serve is not None
        os.kill(self.serve.pid, signal.SIGKILL)
        self.serve.proc.wait(timeout=10)
        self.serve.stop()  # closes the log; the group is gone already
        self.serve = None
        wait_for(
            lambda: self.worker_pid() is None or not pid_alive(self.worker_pid() or 0),
            15,
            "the worker to die with serve",
        )

    def token(self) -> str:
        if self._token is None:
            with session_scope(self.settings.database_url) as db:
                _, issued = accounts.create_user_with_token(
                    db, email=f"{uuid.uuid4().hex[:12]}@example.org"
                )
                self._token = issued.plaintext
        return self._token

    def client(self) -> Client:
        return Client(self.base_url, self.token(), timeout_s=60.0)

    def worker_pid(self) -> int | None:
        try:
            return int((self.data_dir / "worker.pid").read_text().strip())
        except (FileNotFoundError, ValueError):
            return None

    def pool_children(self) -> list[int]:
        pid = self.worker_pid()
        if pid is None:
            return []
        try:
            text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
        except FileNotFoundError:
            return []
        return [int(p) for p in text.split()]
