"""Process pools for the pipeline's CPU-bound work: one single-threaded process per core.

OpenSim IK and the per-trial steps are single-threaded CPU work, so parallelism comes from
processes. Children come from a fork server that has already imported OpenSim and the
pipeline (a child starts in milliseconds instead of re-importing them), and each child is
held to one thread, so ``workers`` processes use ``workers`` cores and no more.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

#: Read by numpy's BLAS, OpenMP and MKL when a child first loads them.
_ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
_PRELOAD = ["pipeline.opensim.scaling", "pipeline.process"]
#: Top-level packages of ours: those of their modules this process has loaded are preloaded too.
_OURS = frozenset({"pipeline", "services", "benchmarks", "training"})


def _preload() -> list[str]:
    """What the fork server imports. Each child re-runs the entry-point script (multiprocessing
    does, for a ``__main__`` run from a file; the server's own "__main__" preload never happens
    on Python 3.11: ensure_running asks for a "main_path" key that get_preparation_data names
    "init_main_from_path"), so every module of ours already loaded here is preloaded: the
    script's imports then cost a child nothing. `markerflow`'s took 0.18-0.27 s a child, on the
    critical path of every chunked IK."""
    ours = sorted(n for n in list(sys.modules) if n.split(".")[0] in _OURS)
    return [*_PRELOAD, *(n for n in ours if n not in _PRELOAD)]


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int) -> int:
    if workers < 1:
        raise ValueError(f"ik_workers must be 1 or more (one per core: {default_workers()})")
    return workers


def warm_up() -> None:
    """Start the fork server now, so that it imports OpenSim and the pipeline (seconds) in its
    own process while this one works, not when the first chunk is due. Idempotent."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return
    if multiprocessing.current_process()._config.get("daemon", False):
        return  # a Celery child forks directly (see process_pool)
    from multiprocessing import forkserver

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(_preload())
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)
    try:
        forkserver.ensure_running()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _one_thread() -> None:
    os.environ.update(_ONE_THREAD)


@contextmanager
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` single-threaded processes forked from a preloaded server."""
    check_workers(workers)
    me = multiprocessing.current_process()
    daemonic = me._config.get("daemon", False)
    methods = multiprocessing.get_all_start_methods()
    if daemonic and "fork" in methods:
        # A Celery prefork child: single-threaded, with OpenSim loaded already. (Its billiard
        # process state cannot be pickled to a fork server.)
        ctx = multiprocessing.get_context("fork")
    elif "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(_preload())
    else:
        ctx = multiprocessing.get_context("spawn")
    # The fork server (started on first use) and spawned children copy this environment.
    saved = {k: os.environ.get(k) for k in _ONE_THREAD}
    os.environ.update(_ONE_THREAD)
    # A Celery prefork child is marked daemonic, and multiprocessing then refuses to start
    # children (they could outlive it). These cannot: the pool is shut down, its processes
    # joined, before this returns, and they exit on their own when their parent's pipe closes.
    me._config["daemon"] = False
    try:
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_one_thread) as pool:
            yield pool
    finally:
        me._config["daemon"] = daemonic
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
