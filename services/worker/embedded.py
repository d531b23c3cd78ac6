"""`markerflow serve`: the API and one Celery worker on one machine, with no servers to install.

The database is SQLite, the broker kombu's SQLAlchemy transport on another SQLite file (made
crash-safe by services.worker.transport) and results a third; set `MARKERFLOW_REDIS_URL` to use
Redis for the broker and results instead. The worker is a real `celery worker` subprocess
(prefork, one process, both queues), in its own process group so the terminal's Ctrl-C reaches
only `serve`, which then stops it. services.worker.supervisor restarts it when it dies, and it
dies with `serve`.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import IO

from redis.exceptions import RedisError

from pipeline.parallel import pid_alive
from services.processes import die_with_parent
from services.settings import Settings
from services.worker.app import (
    SAFE_REDIS_TRANSPORT,
    SAFE_SQLA_TRANSPORT,
    THREAD_ENV,
    broker_settings,
    celery_config,
    get_worker_settings,
)
from services.worker.queues import Queue
from services.worker.redis_transport import restore_owned
from services.worker.transport import restore_all

log = logging.getLogger(__name__)

STOP_GRACE_S = 20.0
READY_MARK = " ready."


class EmbeddedError(RuntimeError):
    """`serve` cannot start; the message says why and what to do."""


def worker_command(
    *,
    concurrency: int = 1,
    pool: str = "prefork",
    loglevel: str = "INFO",
    pidfile: Path | None,
    instance_id: str = "",
) -> list[str]:
    cmd = [
        sys.executable,
        "-m",
        "celery",
        "-A",
        "services.worker.app",
        "worker",
        "-Q",
        ",".join(q.value for q in Queue),
        "--concurrency",
        str(concurrency),
        "--pool",
        pool,
        "--loglevel",
        loglevel,
        "--hostname",
        f"markerflow-{instance_id}@%h" if instance_id else "markerflow@%h",
        "--without-gossip",
        "--without-mingle",
    ]
    if pidfile is not None:
        cmd += ["--pidfile", str(pidfile)]
    return cmd


def worker_env(settings: Settings, extra: dict[str, str] | None = None) -> dict[str, str]:
    """This process's environment with the settings' resolved paths (so the worker uses the
    same files whatever its working directory) and one thread per library."""
    env = dict(os.environ)
    env.update(
        MARKERFLOW_DATA_DIR=str(settings.data_dir),
        MARKERFLOW_DATABASE_URL=settings.database_url,
        MARKERFLOW_ARTIFACTS_DIR=str(settings.artifacts_dir),
        MARKERFLOW_ENVIRONMENT=settings.environment,
    )
    if settings.redis_url:
        env["MARKERFLOW_REDIS_URL"] = settings.redis_url
    env.update({var: "1" for var in THREAD_ENV})
    # `python -m celery` puts the working directory first on the import path: a folder
    # there with its own `models/` or `pipeline/` would shadow the installed project.
    env["PYTHONSAFEPATH"] = "1"
    env.update(extra or {})
    return env


class WorkerProcess:
    """A `celery worker` subprocess: start it, wait for it, stop (or kill) it."""

    def __init__(
        self,
        settings: Settings,
        *,
        log_path: Path | None = None,
        env: dict[str, str] | None = None,
        pool: str = "prefork",
    ) -> None:
        self.settings = settings
        self.log_path = log_path
        self.env = env
        self.pool = pool
        self.pidfile = settings.data_dir / "worker.pid"
        #: The id of the last worker started on this data dir (see services.worker.app).
        self.idfile = settings.data_dir / "worker.id"
        self.instance_id: str | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None

    def check_not_running(self) -> None:
        """EmbeddedError if a worker from an earlier run still holds the pidfile."""
        try:
            pid = int(self.pidfile.read_text().strip())
        except (FileNotFoundError, ValueError):
            return
        if pid_alive(pid):
            raise EmbeddedError(
                f"a markerflow worker (pid {pid}) is still running on {self.settings.data_dir}; "
                f"stop it (kill {pid}) before starting another"
            )
        # Its main process is gone; pool processes left in its group (it led one) go too.
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        self.pidfile.unlink(missing_ok=True)

    def last_instance_id(self) -> str | None:
        """The id of the worker started last on this data dir, by this or an earlier serve."""
        try:
            return self.idfile.read_text().strip() or None
        except FileNotFoundError:
            return None

    def start(self) -> WorkerProcess:
        self.check_not_running()
        out: IO[bytes] | None = None
        if self.log_path is not None:
            self._log = out = open(self.log_path, "ab")  # noqa: SIM115 (closed in stop)
        # A new id per start: what a dead worker held is told apart from its successor's.
        self.instance_id = uuid.uuid4().hex[:12]
        self.idfile.write_text(self.instance_id + "\n")
        env = {**(self.env or {}), "MARKERFLOW_WORKER_INSTANCE_ID": self.instance_id}
        self.proc = subprocess.Popen(
            worker_command(pool=self.pool, pidfile=self.pidfile, instance_id=self.instance_id),
            env=worker_env(self.settings, env),
            stdout=out,
            stderr=subprocess.STDOUT if out is not None else None,
            start_new_session=True,
            # No worker outlives serve (killed with -9) holding the pidfile.
            preexec_fn=die_with_parent,
        )
        return self

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Block until the worker logs that it is ready (needs `log_path`)."""
        if self.proc is None or self.log_path is None:
            raise EmbeddedError("start the worker with a log_path to wait for it")
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise EmbeddedError(
                    f"the worker exited with code {self.proc.returncode}; see {self.log_path}"
                )
            if READY_MARK in self.log_path.read_text(errors="replace"):
                return
            time.sleep(0.2)
        raise EmbeddedError(f"the worker was not ready after {timeout_s} s; see {self.log_path}")

    def _signal(self, sig: signal.Signals, *, group: bool = False) -> None:
        # Shutdown signals go to the main process, which stops its pool in order.
        if self.proc is not None and self.proc.poll() is None:
            if group:
                os.killpg(self.proc.pid, sig)
            else:
                self.proc.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL the worker and its pool processes at once, as a crash would."""
        self._signal(signal.SIGKILL, group=True)
        self._reap(5.0)
        self._close_log()

    def _close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def stop(self, grace_s: float = STOP_GRACE_S) -> None:
        """Warm shutdown (finish the current task); after `grace_s`, a cold one, then SIGKILL.
        Tasks cut short are delivered again on the next start (acks_late)."""
        if self.proc is None:
            return
        self._signal(signal.SIGTERM)
        if not self._reap(grace_s):
            self._signal(signal.SIGQUIT)
            if not self._reap(5.0):
                self.kill()
        self._close_log()

    def reap_group(self) -> None:
        """After the main process exited: collect it and SIGKILL its pool processes."""
        self._reap(0.0)
        self._close_log()

    def _reap(self, timeout_s: float) -> bool:
        assert self.proc is not None
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return False
        # Pool processes live in the same group; make sure none outlives its parent.
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return True


def recover_broker(settings: Settings, dead_worker_id: str | None) -> int:
    """Redeliver now what a dead worker took and never acked; returns how many.

    The embedded SQLite broker, which only our one worker reads: every taken message.
    Redis, which other workers may share: only those of `dead_worker_id` (none if None); if
    Redis cannot be reached, they come back after the visibility timeout instead.
    """
    url, transport = broker_settings(settings)
    if transport == SAFE_SQLA_TRANSPORT:
        count = restore_all(url)
    elif transport == SAFE_REDIS_TRANSPORT and dead_worker_id:
        options = celery_config(settings, get_worker_settings())["broker_transport_options"]
        try:
            count = restore_owned(url, options, dead_worker_id)
        except (OSError, RedisError) as exc:
            log.error(
                "could not redeliver the tasks of worker %s now (%s); Redis redelivers them "
                "after the visibility timeout",
                dead_worker_id,
                exc,
            )
            return 0
    else:
        return 0
    if count:
        log.warning("redelivering %d task(s) taken by a worker that is gone", count)
    return count
