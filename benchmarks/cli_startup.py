"""What every `markerflow` run pays before its own work: start-up per command, in seconds.

Each is the best of ``repeats`` fresh processes (the least disturbed by other load), as a
user runs them:

* ``help``: `markerflow --help`, start to exit;
* ``process_help``: `markerflow process --help`;
* ``process_work_starts``: `markerflow process SESSION` from start until the command's own
  function is entered (arguments parsed, its module imported), measured by a probe that
  stops the command there; what it then imports (the pipeline, OpenSim) is its work.

Reported as numbers, never asserted: the machine's load moves them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Runs the CLI and, when the command's function is entered, prints the wall clock and exits.
_WORK_PROBE = """
import sys, time
from services.cli import lazy_group

def load(self, entry, _load=lazy_group.LazyGroup.load):
    command = _load(self, entry)
    def entered(*args, **kwargs):
        print(f"entered {time.time():.6f}", flush=True)
        raise SystemExit(0)
    command.callback = entered
    return command

lazy_group.LazyGroup.load = load
from services.cli.main import app
app(sys.argv[1:], prog_name="markerflow")
"""


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH")
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{path}" if path else str(ROOT)}


def _wall_s(args: list[str]) -> float:
    """Wall seconds of one fresh `markerflow ARGS` run, start to exit."""
    cmd = [sys.executable, "-c", "from services.cli.main import app; app()", *args]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=_env(), capture_output=True, cwd=ROOT)
    return time.perf_counter() - t0


def _until_work_s(args: list[str]) -> float:
    """Seconds from starting `markerflow ARGS` until its command's function is entered."""
    t0 = time.time()
    done = subprocess.run(
        [sys.executable, "-c", _WORK_PROBE, *args],
        check=True,
        env=_env(),
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("entered ")]
    if not lines:
        raise RuntimeError(f"markerflow {' '.join(args)} never reached its command: {done.stderr}")
    return float(lines[-1].split()[1]) - t0


def cli_startup(session_dir: Path, repeats: int = 5) -> dict[str, float]:
    """Best-of-``repeats`` start-up seconds per command (module docstring)."""
    runs = {
        "help": lambda: _wall_s(["--help"]),
        "process_help": lambda: _wall_s(["process", "--help"]),
        "process_work_starts": lambda: _until_work_s(["process", str(session_dir)]),
    }
    return {name: min(run() for _ in range(repeats)) for name, run in runs.items()}


def process_wall(session_root: Path, out: Path, ik_workers: int) -> float:
    """`markerflow process` on the session in a fresh process, start to exit (s)."""
    command = [
        str(Path(sys.executable).with_name("markerflow")),
        "process",
        str(session_root),
        "-o",
        str(out),
        "--ik-workers",
        str(ik_workers),
    ]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"markerflow process failed:\n{(done.stdout + done.stderr)[-3000:]}")
    return wall
