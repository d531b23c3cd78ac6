from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from pipeline.parallel import pid_alive
from services.processes import LoggedProcess, ProcessExitedError

# A parent that ignores SIGTERM and has a child in its group: stop() must still end both.
STUBBORN = """
import signal, subprocess, sys, time
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
print("child", child.pid, flush=True)
time.sleep(60)
"""

# A parent (as a bench run under `timeout`) that starts a LoggedProcess child, then waits.
PARENT = """
import os, sys, time
from pathlib import Path
from services.processes import LoggedProcess
child = LoggedProcess([sys.executable, "-c", "import time; time.sleep(60)"], dict(os.environ),
                      Path(sys.argv[1]))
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


def test_stop_kills_the_whole_group_after_the_grace(tmp_path: Path) -> None:
    proc = LoggedProcess([sys.executable, "-c", STUBBORN], dict(os.environ), tmp_path / "p.log")
    child = int(_wait_for_line(proc, "child ").split()[1])
    proc.check_alive("stubborn")
    proc.stop(signal.SIGTERM, grace_s=0.5)
    assert not proc.alive()
    deadline = time.monotonic() + 5
    while pid_alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_alive(child)


def test_an_exited_process_is_reported_with_its_log(tmp_path: Path) -> None:
    code = "print('boom'); raise SystemExit(3)"
    proc = LoggedProcess([sys.executable, "-c", code], dict(os.environ), tmp_path / "p.log")
    proc.proc.wait(timeout=20)
    with pytest.raises(ProcessExitedError, match=r"the API exited \(3\):\nboom"):
        proc.check_alive("the API")
    proc.stop()


def test_a_child_dies_when_its_parent_is_killed(tmp_path: Path) -> None:
    # kill -9 runs no cleanup in the parent: only the kernel (PR_SET_PDEATHSIG) can end the
    # child, which would otherwise live on and, as a worker, take tasks from a shared Redis.
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    cmd = [sys.executable, "-c", PARENT, str(tmp_path / "c.log")]
    parent = LoggedProcess(cmd, env, tmp_path / "p.log")
    child = int(_wait_for_line(parent, "child ").split()[1])
    try:
        assert pid_alive(child)
        os.kill(parent.pid, signal.SIGKILL)
        parent.proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while pid_alive(child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not pid_alive(child)
    finally:
        parent.stop()
        if pid_alive(child):  # the failure above: leave no sleeper behind
            os.kill(child, signal.SIGKILL)
