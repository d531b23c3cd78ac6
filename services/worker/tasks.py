"""The Celery tasks: one per pipeline step, plus `finalize`, each taking ids only.

A task re-reads the run from the database (`context.load_run_context`), skips itself when its
step is already done and its artifacts exist (a retry, a redelivery after a crash), calls the
step's function, copies the step's files to their artifact keys, and records the step. The
tasks, their outputs and requirements come from the steps' table (`pipeline.run.steps`).

Failures: a `PipelineError` (the user's data) fails the step with its message, the run and the
trial, keeps earlier steps' artifacts and stops the chain, with no retry. Transient errors (the
database or Redis unreachable, storage I/O) are retried with exponential backoff; when the
retries run out they are recorded like any other failure, by `StepTask.on_failure`, which Celery
also calls (in the worker's main process) when a hard time limit kills a task.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from celery import Task, current_app, shared_task
from celery.exceptions import SoftTimeLimitExceeded, TimeLimitExceeded
from celery.signals import worker_init, worker_process_init
from kombu.exceptions import OperationalError as KombuOperationalError
from sqlalchemy.exc import OperationalError, SQLAlchemyError

from pipeline.errors import PipelineError
from pipeline.report import report_versions, step_entry, trial_report
from pipeline.run import process
from pipeline.run.steps import Step, StepInputs, by_name
from pipeline.uncertainty.flags import trust_summary
from services.db.engine import dispose_engines, session_scope
from services.db.enums import ArtifactKind, StepName, TrialKind
from services.path_redaction import redact_paths, redact_tree
from services.settings import Settings, get_settings
from services.storage import ArtifactStore, LocalArtifactStore
from services.worker import records, warmup
from services.worker.app import THREAD_ENV, get_worker_settings
from services.worker.context import RunContext, load_run_context
from services.worker.queues import STEP_OF, STEPS_OF, TIME_LIMITS, TaskName
from services.worker.records import Output, StaticPending, StepNotReady
from services.worker.session_scaling import TrialsPending, session_scaling_trials

log = logging.getLogger(__name__)

MAX_RETRIES = 5


def _transient_errors() -> tuple[type[BaseException], ...]:
    errors: list[type[BaseException]] = [
        OperationalError,
        KombuOperationalError,
        OSError,
        StepNotReady,
    ]
    try:
        from redis.exceptions import ConnectionError as RedisConnectionError
        from redis.exceptions import TimeoutError as RedisTimeoutError
    except ImportError:  # the SQLite-only install has no redis client
        return tuple(errors)
    return (*errors, RedisConnectionError, RedisTimeoutError)


TRANSIENT_ERRORS = _transient_errors()


@worker_init.connect
def prepare_worker(**_: Any) -> None:
    """In the main process, before the pool forks (services.worker.warmup)."""
    warmup.prepare_parent()


@worker_process_init.connect
def init_process(**_: Any) -> None:
    """One thread per worker process for BLAS/OpenMP, OpenCV and (via EnhancerConfig and the
    pose sessions, whose default is 1) onnxruntime: concurrency comes from processes, and N
    processes x all cores each would oversubscribe the machine. Then drop any database
    connection inherited from the parent through fork, and open this process's own
    connections before its first task needs them (services.worker.warmup)."""
    for var in THREAD_ENV:
        os.environ[var] = "1"
    import cv2

    cv2.setNumThreads(1)
    dispose_engines()
    warmup.warm_child(current_app)


def failure_message(name: TaskName, exc: BaseException) -> str:
    limits = TIME_LIMITS[name]
    step = name.value.removeprefix("markerflow.")
    if isinstance(exc, PipelineError):
        return str(exc)
    if isinstance(exc, StaticPending):
        return f"{exc}, and IK waited as long as it may; process the static trial first"
    if isinstance(exc, TrialsPending):
        return f"{exc}, and waited as long as it may; process those trials again"
    if isinstance(exc, SoftTimeLimitExceeded):
        return (
            f"{step} ran longer than its {limits.soft_s} s limit and was stopped; split the "
            "recording into shorter trials"
        )
    if isinstance(exc, TimeLimitExceeded):
        return f"{step} ran past its hard {limits.hard_s} s limit; its worker process was killed"
    if isinstance(exc, TRANSIENT_ERRORS):
        return f"gave up after {MAX_RETRIES} retries: {type(exc).__name__}: {exc}"
    return f"internal error ({type(exc).__name__}: {exc}); see the worker log"


class StepTask(Task):
    """Base of every markerflow task: late acks, transient retries, failures recorded."""

    acks_late = True
    reject_on_worker_lost = True
    # Expected failures: the worker logs them without a traceback (the step records why).
    throws = (PipelineError, StaticPending, TrialsPending)
    autoretry_for = TRANSIENT_ERRORS
    retry_backoff = 2
    retry_backoff_max = 60
    retry_jitter = True
    max_retries = MAX_RETRIES

    def on_failure(self, exc: Exception, task_id: str, args: Any, kwargs: Any, einfo: Any) -> None:
        run_id = args[0] if args else kwargs.get("run_id")
        name = TaskName(self.name)
        if not isinstance(exc, PipelineError | StaticPending | TrialsPending):
            log.error("%s[%s] for run %s failed: %r", self.name, task_id, run_id, exc)
        settings = get_settings()
        message = failure_message(name, exc)
        shown = redact_paths(message, settings)
        if shown != message:  # the user sees no server paths; the log keeps them
            log.warning("%s for run %s failed: %s", self.name, run_id, message)
        try:
            with session_scope(settings.database_url) as db:
                records.record_failure(db, run_id, STEPS_OF[name], exc, shown)
        except SQLAlchemyError:
            # The run stays "running"; the log is all that is left to say why.
            log.exception("could not record the failure of run %s (%s)", run_id, self.name)


def _worker_id(task: Task) -> str:
    return f"{task.request.hostname or socket.gethostname()} pid {os.getpid()}"


#: The database URL and the artifact store a task works on.
Where = tuple[str, ArtifactStore]


def _where(settings: Settings) -> Where:
    return settings.database_url, LocalArtifactStore.from_settings(settings)


def _skipped(run_id: int, name: TaskName, why: str) -> dict[str, Any]:
    log.info("%s for run %s skipped: %s", name.value, run_id, why)
    return {"run_id": run_id, "task": name.value, "skipped": why}


def outputs(ctx: RunContext, name: TaskName, camera: str | None) -> list[Output]:
    """The files the task's step writes, and their artifacts."""
    if name not in STEP_OF:
        raise ValueError(f"{name} writes no step outputs")
    step = STEP_OF[name]
    index_camera = camera if step.per_camera else None
    return [
        records.output(
            ctx, f.path(ctx.out, ctx.trial, camera), ArtifactKind(f.artifact), index_camera
        )
        for f in step.writes
    ]


def _required(step: Step) -> tuple[StepName, ...]:
    return tuple(StepName(by_name(r).main) for r in step.requires if not by_name(r).per_camera)


#: The steps that must be done before a task starts (checked, since a duplicate delivery can
#: run a chain's next task before this one's predecessor finished). A per-camera step is
#: checked by its cameras' artifacts instead (records.sync_pose_step).
REQUIRES: dict[TaskName, tuple[StepName, ...]] = {
    name: _required(step) for name, step in STEP_OF.items() if _required(step)
}


def _compute(ctx: RunContext, name: TaskName, camera: str | None, model: Path | None) -> dict:
    inputs = StepInputs(
        ctx.session, ctx.trial, ctx.out, ctx.config, camera, model, ctx.scaling_trials
    )
    return STEP_OF[name].run(inputs)


#: What computes a step's outputs: the step's own function (a rehearsal passes another).
Compute = Callable[[RunContext, TaskName, str | None, Path | None], dict]


def run_step(
    task: Task,
    run_id: int,
    name: TaskName,
    camera: str | None = None,
    *,
    where: Where | None = None,
    compute: Compute = _compute,
) -> dict:
    """Everything a step task does; see the module docstring. `where`: the database and
    store (default: the settings'), for services.worker.rehearsal."""
    settings = get_settings()
    url, store = where or _where(settings)
    step = STEP_OF[name]
    steps = STEPS_OF[name]
    worker = _worker_id(task)
    model: Path | None = None
    with session_scope(url) as db:
        if records.run_is_finished(db, run_id):
            return _skipped(run_id, name, "the run is already done or failed")
        ctx = load_run_context(db, store, run_id)
        if camera is not None and camera not in ctx.cameras:
            raise PipelineError(f"run {run_id} does not use camera {camera!r}")
        outs = outputs(ctx, name, camera)
        if step.per_camera:
            done = records.outputs_exist(db, store, run_id, outs)
            if done:
                records.sync_pose_step(db, store, ctx)
        else:
            done = records.steps_done(db, run_id, steps) and records.outputs_exist(
                db, store, run_id, outs
            )
        if done:
            records.touch_worker(db, run_id, worker=worker)
            return _skipped(run_id, name, "done before, its artifacts exist")
        after_cameras = any(by_name(r).per_camera for r in step.requires)
        if after_cameras and not records.sync_pose_step(db, store, ctx):
            raise StepNotReady(f"run {run_id}: not every camera's 2D keypoints are in yet")
        if not records.steps_done(db, run_id, REQUIRES.get(name, ())):
            raise StepNotReady(f"run {run_id}: {name.value} needs {REQUIRES[name]} done first")
        try:
            if step.needs_model:
                model = records.static_model(db, store, ctx)
            if step.per_session and ctx.kind == TrialKind.DYNAMIC:
                ctx = replace(ctx, scaling_trials=session_scaling_trials(db, store, ctx))
        except (StaticPending, TrialsPending) as exc:
            wait = get_worker_settings()
            raise task.retry(
                exc=exc, countdown=wait.static_wait_s, max_retries=wait.static_wait_tries
            ) from exc
        stem = step.name
        if camera is not None:
            stem = f"{stem}-cam{ctx.camera_index[camera]}"
        again = records.mark_started(records.work_dir(ctx) / "steps" / f"{stem}.started")
        records.begin(db, run_id, steps, worker=worker, redelivered=again)

    start = time.perf_counter()
    result = compute(ctx, name, camera, model)
    seconds = time.perf_counter() - start
    stored = [(o, store.put_file(o.key, o.path)) for o in outs]
    entry = step_entry(step.name, camera)  # the report's key (pipeline.report)
    records.write_json(
        records.work_dir(ctx) / "steps" / f"{stem}.json",
        {"entry": entry, "result": result, "seconds": seconds},
    )
    with session_scope(url) as db:
        if step.per_camera:
            out, obj = stored[0]
            records.record_pose_camera(db, store, ctx, out, obj, seconds)
        else:
            records.register(db, run_id, StepName(step.main), stored)
            records.finish_steps(db, run_id, steps, seconds)
            if StepName.ENHANCEMENT in steps:  # what enhancer.model 'auto' resolved to
                records.record_enhancer(db, run_id, result["model"], result["version"])
            if StepName.UNCERTAINTY in steps:
                records.record_trust(db, run_id, trust_summary(result))
    return {"run_id": run_id, "task": name.value, "camera": camera, "seconds": seconds}


def _report(ctx: RunContext, run: dict[str, Any]) -> dict[str, Any]:
    """The run's report (pipeline.report), from each step's result file: the same schema and
    keys as `markerflow process` writes."""
    done = []
    for path in sorted((records.work_dir(ctx) / "steps").glob("*.json")):
        doc = json.loads(path.read_text())
        camera = doc["result"].get("camera") if path.stem.startswith("pose-") else None
        # A step finished before files named their entry: pose-cam<i> holds its camera.
        doc.setdefault("entry", step_entry("pose", camera) if camera else path.stem)
        done.append(doc)
    order = {name: i for i, name in enumerate(s.name for s in STEP_OF.values())}
    done.sort(key=lambda d: (order.get(d["entry"].partition(":")[0], len(order)), d["entry"]))
    results = {d["entry"]: d["result"] for d in done}  # in the table's order, as the CLI's
    asked = run["model_versions"].get("enhancer")
    return trial_report(
        trial=ctx.trial_name,
        kind=ctx.kind.value,
        results=results,
        seconds={d["entry"]: d["seconds"] for d in done},
        versions=report_versions(
            run["pipeline_version"],
            process.ALGORITHMS,
            results,
            asked["name"] if isinstance(asked, dict) else ctx.config.enhancer.model,
            ctx.config.pose.model,
        ),
        config=ctx.config.to_dict(),
        resources={"ik_workers": ctx.config.ik_workers},
        service={"trial_id": ctx.trial_id, "run_id": ctx.run_id},
    ).document()


def finalize_run(task: Task, run_id: int, *, where: Where | None = None) -> dict:
    """Write report.json, mark steps that do not apply to the trial's kind done, and the run
    and trial done. `where`: as `run_step`'s."""
    settings = get_settings()
    url, store = where or _where(settings)
    with session_scope(url) as db:
        if records.run_is_finished(db, run_id):
            return _skipped(run_id, TaskName.FINALIZE, "the run is already done or failed")
        ctx = load_run_context(db, store, run_id)
        scaled_itself = records.own_model_key(db, run_id) is not None
        needed = records.applicable_steps(ctx.kind, ctx.config, scaled_itself)
        if not records.steps_done(db, run_id, needed):
            raise StepNotReady(f"run {run_id}: not every step is done yet")
        records.touch_worker(db, run_id, worker=_worker_id(task))
        run = records.require_run(db, run_id)
        meta = {"pipeline_version": run.pipeline_version, "model_versions": run.model_versions}
    out = records.output(ctx, records.work_dir(ctx) / "report.json", ArtifactKind.REPORT_JSON)
    records.write_json(out.path, redact_tree(_report(ctx, meta), settings))
    obj = store.put_file(out.key, out.path)
    with session_scope(url) as db:
        if records.run_is_finished(db, run_id):
            return _skipped(run_id, TaskName.FINALIZE, "finished meanwhile")
        records.register(db, run_id, needed[-1], [(out, obj)])
        records.finish_run_done(db, run_id, needed)
    return {"run_id": run_id, "task": TaskName.FINALIZE.value, "status": "done"}


def _options(name: TaskName) -> dict[str, Any]:
    limits = TIME_LIMITS[name]
    return {
        "name": name.value,
        "bind": True,
        "base": StepTask,
        "soft_time_limit": limits.soft_s,
        "time_limit": limits.hard_s,
        "ignore_result": not _result_read(name),
    }


def _result_read(name: TaskName) -> bool:
    """Whether anything reads the task's result: a per-camera step's, which a chord counts
    (orchestration joins the cameras' tasks), and finalize's, whose task id stands for the
    run. Any other result would be one more write to the result backend per task, unread."""
    return name == TaskName.FINALIZE or STEP_OF[name].per_camera


def _register(name: TaskName, step: Step) -> Task:
    """The step's task: `(run_id, camera)` for a per-camera step, else `(run_id)`."""
    if step.per_camera:

        def run(self: Task, run_id: int, camera: str) -> dict:
            return run_step(self, run_id, name, camera)
    else:

        def run(self: Task, run_id: int) -> dict:
            return run_step(self, run_id, name)

    run.__name__ = run.__qualname__ = step.name
    return shared_task(**_options(name))(run)


#: One task per step of the table, named after it (markerflow.pose, ...).
STEP_TASKS: dict[str, Task] = {step.name: _register(name, step) for name, step in STEP_OF.items()}


@shared_task(**_options(TaskName.FINALIZE))
def finalize(self: Task, run_id: int) -> dict:
    return finalize_run(self, run_id)
