"""How much parallel work the machine gives `bench speed`'s IK pool right now.

Two measures, both taken just before a repeat's IK:

* ``parallel_cpu``: the CPU seconds ``workers`` busy pool processes get together over what one
  gets alone, in the same wall time. It says whether the cores are free (about 1.0 on a
  2-core machine whose other users keep it busy).
* ``parallel_ik_throughput``: IK work itself. The same piece of the trial is solved by one
  pool process alone, then by ``workers`` processes at once; the throughput is ``workers``
  times the lone solve's time over the slowest concurrent one. On a virtual machine the CPU
  seconds can be there while the work is not: two vCPUs that share a physical core, or a
  host that slows both, give each process its CPU time at a lower speed. A chunked IK cannot
  beat this ratio, whatever its chunks.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from pipeline.opensim.ik import run_ik
from pipeline.parallel import process_pool, warm_up
from pipeline.trajectories import MarkerTrajectories


def start_pool() -> None:
    """Start the fork server and fork once, so later pools start warm."""
    warm_up()
    with process_pool(1) as pool:
        pool.submit(os.getpid).result()  # returns once the server has preloaded and forked


def _spin(seconds: float) -> float:
    """CPU seconds this process gets while busy for ``seconds`` of wall time."""
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        pass
    return time.process_time() - c0


def parallel_cpu(workers: int, seconds: float = 0.5) -> float:
    """CPU ``workers`` busy pool processes get together over what one gets alone."""
    with process_pool(workers) as pool:
        list(pool.map(_spin, [0.0] * workers))  # every process started before timing
        one = pool.submit(_spin, seconds).result()
        together = sum(pool.map(_spin, [seconds] * workers))
    return together / one


def _solve_s(args: tuple[Path, MarkerTrajectories, Path]) -> float:
    model, piece, out = args
    t0 = time.perf_counter()
    run_ik(model, piece, out, name="capacity")
    return time.perf_counter() - t0


def parallel_ik_throughput(
    model: Path, markers: MarkerTrajectories, out: Path, workers: int, frames: int = 25
) -> float:
    """IK work ``workers`` pool processes do at once over what one does alone: the first
    ``frames`` frames solved alone, then by each of ``workers`` processes together."""
    piece = markers.frames(0, min(frames, markers.n_frames))
    jobs = [(model, piece, out / f"capacity{i}") for i in range(workers)]
    with process_pool(workers) as pool:
        list(pool.map(_solve_s, jobs))  # every process started and warm before timing
        alone = pool.submit(_solve_s, jobs[0]).result()
        together = list(pool.map(_solve_s, jobs))
    return workers * alone / max(together)
