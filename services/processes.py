"""A subprocess in its own process group, its output appended to a log file: how `bench
service` and the end-to-end tests run an API or a worker next to themselves. It dies with the
process that started it, so a bench killed by `timeout` leaves no worker behind to take tasks
from a shared Redis."""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
from pathlib import Path
from typing import IO

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """In the child, between fork and exec: SIGKILL it when the thread that started it dies
    (even by kill -9, which runs no cleanup of ours). Linux only; elsewhere a no-op."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
    except OSError:
        return
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


class ProcessExitedError(RuntimeError):
    """The process ended while it was expected to be running."""


class LoggedProcess:
    def __init__(
        self, cmd: list[str], env: dict[str, str], log_path: Path, cwd: Path | None = None
    ) -> None:
        self.log_path = log_path
        self._log: IO[bytes] = open(log_path, "ab")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            cmd,
            env=env,
            cwd=cwd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=die_with_parent,  # only a prctl call between fork and exec
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def tail(self, n: int = 3000) -> str:
        return self.log_path.read_text(errors="replace")[-n:]

    def check_alive(self, what: str) -> None:
        if not self.alive():
            raise ProcessExitedError(f"{what} exited ({self.proc.returncode}):\n{self.tail()}")

    def stop(self, sig: signal.Signals = signal.SIGTERM, grace_s: float = 20.0) -> None:
        """Send `sig`, wait up to `grace_s`, then kill whatever is left of the group (a
        worker's pool children, uvicorn's processes)."""
        if self.alive():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)
        self._log.close()


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (the OS picks it)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
