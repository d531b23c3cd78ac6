"""Process pools: a kept pool is reused, replaced when broken, and never outlives its owner."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import pytest

from pipeline.parallel import kept_pool, pid_alive

ROOT = Path(__file__).resolve().parents[2]

# A process that keeps a pool of two (all its processes started), then waits to be killed.
OWNER = """
import time
from pipeline.parallel import kept_pool
if __name__ == "__main__":
    with kept_pool(2):
        pass
    print("ready", flush=True)
    time.sleep(60)
"""


def _pids(workers: int, tasks: int = 8) -> set[int]:
    with kept_pool(workers) as pool:
        return {f.result() for f in [pool.submit(_slow_pid) for _ in range(tasks)]}


def _slow_pid() -> int:
    time.sleep(0.05)  # long enough that every process of the pool takes a task
    return os.getpid()


def test_a_kept_pool_is_reused_and_grows_when_asked_for_more() -> None:
    first = _pids(1)  # this process's kept pool: new, or left by an earlier test's chunked IK
    assert first and os.getpid() not in first
    assert _pids(1) == first  # the same processes, not new ones
    bigger = _pids(len(first) + 1)
    assert len(bigger) == len(first) + 1 and bigger.isdisjoint(first)  # replaced
    assert _pids(1) == bigger  # a bigger pool serves a smaller request


def test_a_broken_kept_pool_raises_once_and_is_replaced() -> None:
    before = _pids(1)
    os.kill(min(before), signal.SIGKILL)
    with pytest.raises(BrokenProcessPool), kept_pool(1) as pool:
        for _ in range(20):  # the pool notices the lost process within a few tasks
            pool.submit(_slow_pid).result()
    after = _pids(1)
    assert after and after.isdisjoint(before)


def test_a_kept_pool_dies_with_its_owner_even_by_kill_9() -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    owner = subprocess.Popen(
        [sys.executable, "-c", OWNER], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert owner.stdout is not None
        assert owner.stdout.readline().strip() == "ready"
        # its fork server and the pool's two processes, forked by that server
        family = _descendants(owner.pid)
        assert len(family) >= 3 and all(pid_alive(p) for p in family)
        owner.send_signal(signal.SIGKILL)
        owner.wait(timeout=10)
        deadline = time.monotonic() + 10
        while not not any(pid_alive(p) for p in family) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(pid_alive(p) for p in family)
    finally:
        owner.kill()
        owner.wait(timeout=10)


def _descendants(pid: int) -> set[int]:
    parents = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        parents[int(stat.parent.name)] = int(text[text.rindex(")") + 2 :].split()[1])
    found, grew = {pid}, True
    while grew:
        more = {p for p, parent in parents.items() if parent in found} - found
        found |= more
        grew = bool(more)
    return found - {pid}
