from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from services.processes import LoggedProcess, ProcessExitedError

# A parent that ignores SIGTERM and has a child in its group: stop() must still end both.
STUBBORN = """
import signal, subprocess, sys, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
print("child", child.pid, flush=True)
time.sleep(60)
"""


def _wait_for_line(proc: LoggedProcess, prefix: str) -> str:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        for line in proc.tail().splitlines():
            if line.startswith(prefix):
                return line
        time.sleep(0.05)
    raise AssertionError(f"no {prefix!r} line in {proc.tail()!r}")


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie waiting for its reaper counts as gone.
    return Path(f"/proc/{pid}/stat").read_text().split(") ")[1].startswith("Z")


def test_stop_kills_the_whole_group_after_the_grace(tmp_path: Path) -> None:
    proc = LoggedProcess([sys.executable, "-c", STUBBORN], dict(os.environ), tmp_path / "p.log")
    child = int(_wait_for_line(proc, "child ").split()[1])
    proc.check_alive("stubborn")
    proc.stop(signal.SIGTERM, grace_s=0.5)
    assert not proc.alive()
    deadline = time.monotonic() + 5
    while not _gone(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(child)


def test_an_exited_process_is_reported_with_its_log(tmp_path: Path) -> None:
    code = "print('boom'); raise SystemExit(3)"
    proc = LoggedProcess([sys.executable, "-c", code], dict(os.environ), tmp_path / "p.log")
    proc.proc.wait(timeout=20)
    with pytest.raises(ProcessExitedError, match=r"the API exited \(3\):\nboom"):
        proc.check_alive("the API")
    proc.stop()
