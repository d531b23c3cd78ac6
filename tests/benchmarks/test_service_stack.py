"""The service benchmark's process accounting."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from benchmarks.service_stack import tree_cpu_s

# A shell whose child burns CPU until killed: the CPU is the grandchild's, not the shell's.
BUSY = f"{sys.executable} -c 'while True: pass'"


def test_tree_cpu_counts_the_children_of_a_process() -> None:
    shell = subprocess.Popen(["sh", "-c", f"{BUSY}; true"])
    try:
        before = tree_cpu_s(shell.pid)
        time.sleep(1.0)
        during = tree_cpu_s(shell.pid) - before
        assert 0.2 < during <= (os.cpu_count() or 1) * 1.0 + 0.2
        own = _own_cpu_s(shell.pid)
        assert own < 0.1  # the shell itself only waits
    finally:
        subprocess.run(["pkill", "-P", str(shell.pid)], check=False)
        shell.wait(timeout=10)


def _own_cpu_s(pid: int) -> float:
    text = open(f"/proc/{pid}/stat").read()
    fields = text[text.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
