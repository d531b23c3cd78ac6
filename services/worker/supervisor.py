"""Keeps `markerflow serve`'s worker alive: when the `celery worker` process dies (kill -9,
out of memory, a crash), the supervisor logs why, makes what it had taken visible again
(so its runs resume at once, not after the visibility timeout), and starts a new one, with
exponential backoff between restarts that comes back down once a worker stays up. With the
embedded broker, that is every taken task; with Redis, which other workers may share, the
tasks recorded as the dead worker's (services.worker.redis_transport).
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from services.settings import Settings
from services.worker.embedded import WorkerProcess, recover_broker

log = logging.getLogger(__name__)

MIN_BACKOFF_S = 1.0
MAX_BACKOFF_S = 30.0
#: A worker up this long resets the backoff: its death is news, not a crash loop.
STABLE_S = 60.0
POLL_S = 0.5


@dataclass(frozen=True)
class WorkerState:
    alive: bool
    pid: int | None
    restarts: int
    last_exit: str | None


def describe_exit(returncode: int) -> str:
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"killed by {name}"
    return f"exited with code {returncode}"


class WorkerSupervisor:
    def __init__(
        self,
        settings: Settings,
        *,
        log_path: Path | None = None,
        env: dict[str, str] | None = None,
        min_backoff_s: float = MIN_BACKOFF_S,
        max_backoff_s: float = MAX_BACKOFF_S,
    ) -> None:
        self.settings = settings
        self.worker = WorkerProcess(settings, log_path=log_path, env=env)
        self.min_backoff_s = min_backoff_s
        self.max_backoff_s = max_backoff_s
        self.restarts = 0
        self.last_exit: str | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._started_at = 0.0

    def start(self) -> WorkerSupervisor:
        self.worker.check_not_running()
        # The last worker on this data dir is dead (a serve killed with -9 took it along).
        recover_broker(self.settings, self.worker.last_instance_id())
        self._thread = threading.Thread(target=self._run, name="worker-supervisor", daemon=True)
        self._thread.start()
        return self

    def _spawn(self) -> None:
        with self._lock:
            self.worker.start()
            self._started_at = time.monotonic()

    def _run(self) -> None:
        # The worker is started from this thread, which lives as long as serve: the worker is
        # told to die with its parent thread (see WorkerProcess.start).
        self._spawn()
        backoff = self.min_backoff_s
        while not self._stop.wait(POLL_S):
            proc = self.worker.proc
            if proc is None or proc.poll() is None:
                continue
            with self._lock:
                self.worker.reap_group()
                self.last_exit = describe_exit(proc.returncode)
            if time.monotonic() - self._started_at >= STABLE_S:
                backoff = self.min_backoff_s
            # Now, not after the backoff: on a shared Redis another worker may take them.
            count = recover_broker(self.settings, self.worker.instance_id)
            log.error(
                "the worker (pid %s) %s; restarting it in %.0f s", proc.pid, self.last_exit, backoff
            )
            if self._stop.wait(backoff):
                return
            self._spawn()
            self.restarts += 1
            log.warning(
                "worker restarted (pid %s, restart %d, %d task(s) redelivered)",
                self.worker.proc.pid if self.worker.proc else None,
                self.restarts,
                count,
            )
            backoff = min(backoff * 2, self.max_backoff_s)

    def state(self) -> WorkerState:
        proc = self.worker.proc
        alive = proc is not None and proc.poll() is None and not self._stop.is_set()
        return WorkerState(alive, proc.pid if proc else None, self.restarts, self.last_exit)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        with self._lock:
            self.worker.stop()
