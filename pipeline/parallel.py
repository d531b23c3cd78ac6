"""Process pools for the pipeline's CPU-bound work: one single-threaded process per core.

OpenSim IK and the per-trial steps are single-threaded CPU work, so parallelism comes from
processes. Children come from a fork server that has already imported OpenSim and the
pipeline (a child starts in milliseconds instead of re-importing them), and each child is
held to one thread, so ``workers`` processes use ``workers`` cores and no more.

:func:`process_pool` starts a pool and stops it on exit; :func:`kept_pool` keeps its
processes for this process's next call (chunked IK: a fresh pool's start and stop, about 30 ms
of a 0.7 s two-core solve on the real sample, are paid once per process, not per trial).
"""

from __future__ import annotations

import multiprocessing
import os
import select
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path

#: Read by numpy's BLAS, OpenMP and MKL when a child first loads them.
_ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
#: The environment the fork server and spawned children start in: one thread, and no working
#: directory on their import path (PYTHON_SAFE_PATH). The server starts as ``python -c``, which
#: puts the working directory first, and there a user's own ``pipeline/`` or ``models/``
#: folder shadowed ours (the editable install's finder comes after the path).
_CHILD_ENV = {**_ONE_THREAD, "PYTHONSAFEPATH": "1"}
_PRELOAD = ["pipeline.opensim.scaling", "pipeline.run.process"]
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
    saved = {k: os.environ.get(k) for k in _CHILD_ENV}
    os.environ.update(_CHILD_ENV)
    try:
        forkserver.ensure_running()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _pool_child(owner: int) -> None:
    """Each pool process: one thread for the work, and gone once ``owner`` (the process that
    made the pool) is, even by kill -9. Otherwise it would wait on its task pipe for ever (its
    siblings hold the pipe open), and keep its fork server alive too (a server's children hold
    the pipe that tells it to exit)."""
    os.environ.update(_ONE_THREAD)
    threading.Thread(target=_exit_with, args=(owner,), name="exit-with-owner", daemon=True).start()


def _exit_with(owner: int) -> None:
    try:
        handle = os.pidfd_open(owner)  # Linux 5.3+: readable once the process has exited
    except (AttributeError, OSError):  # elsewhere, or gone already
        while pid_alive(owner):
            time.sleep(1.0)
    else:
        select.select([handle], [], [])
    os._exit(1)


def pid_alive(pid: int) -> bool:
    """Whether a process with this id is still running (signal 0 checks without sending; one
    of another user's counts; a zombie, exited and waiting for its parent, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:  # not Linux, or gone meanwhile
        return True
    return not stat[stat.rindex(")") + 2 :].startswith("Z")


@contextmanager
def _may_start_processes() -> Iterator[multiprocessing.context.BaseContext]:
    """The context children start from, with this process allowed to start them and their
    environment held to one thread, while the block runs."""
    me = multiprocessing.current_process()
    daemonic = me._config.get("daemon", False)
    methods = multiprocessing.get_all_start_methods()
    ctx: multiprocessing.context.BaseContext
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
    saved = {k: os.environ.get(k) for k in _CHILD_ENV}
    os.environ.update(_CHILD_ENV)
    # A Celery prefork child is marked daemonic, and multiprocessing then refuses to start
    # children (they could outlive it). These cannot: each exits when this process does
    # (_pool_child), and process_pool joins them before it returns.
    me._config["daemon"] = False
    try:
        yield ctx
    finally:
        me._config["daemon"] = daemonic
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextmanager
def process_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` single-threaded processes forked from a preloaded server."""
    check_workers(workers)
    with _may_start_processes() as ctx, _executor(workers, ctx) as pool:
        yield pool


def _executor(workers: int, ctx: multiprocessing.context.BaseContext) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_pool_child, initargs=(os.getpid(),)
    )


#: This process's kept pool: (the pid that made it, its size, the pool).
_kept: tuple[int, int, ProcessPoolExecutor] | None = None


def _start_all(pool: ProcessPoolExecutor, workers: int) -> None:
    """Start every process now: a task submitted while none is idle starts one."""
    for f in [pool.submit(time.sleep, 0.05) for _ in range(workers)]:
        f.result()


@contextmanager
def kept_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A pool of at least ``workers`` processes, as :func:`process_pool` makes them, kept up
    after the block for this process's next call (they exit with it, as every pool process
    does). A pool a child of this process inherited is not used (its threads stayed in the
    parent); a smaller one is replaced; one broken by a lost process raises BrokenProcessPool
    here, once, and is replaced on the next call."""
    global _kept
    check_workers(workers)
    if multiprocessing.current_process()._config.get("daemon", False):
        # A Celery prefork child forks its pools, copies of itself as it was at that moment;
        # they are started per call there, as before, not kept for its later tasks.
        with process_pool(workers) as pool:
            yield pool
        return
    with _may_start_processes() as ctx:
        if _kept is None or _kept[0] != os.getpid() or _kept[1] < workers:
            if _kept is not None and _kept[0] == os.getpid():
                _kept[2].shutdown(wait=True)
            pool = _executor(workers, ctx)
            _start_all(pool, workers)
            _kept = (os.getpid(), workers, pool)
        pool = _kept[2]
        try:
            yield pool
        except BrokenProcessPool:
            _kept = None
            pool.shutdown(wait=False)
            raise
