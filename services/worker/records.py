"""What a task records around its pipeline step: the RunStep, Run and Trial statuses, and the
artifacts, so that running a step twice leaves the same rows as running it once.

Each function works in the caller's transaction and only flushes; the tasks keep those
transactions short, and none is open while a step computes. Within a transaction the run, its
trial and its steps are read once (`held_run`) and changed in place, not queried again by id or
name for every read and every change.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.exc import NoResultFound
from sqlalchemy.orm import Session as DbSession
from sqlalchemy.orm import joinedload, selectinload

from pipeline.config import RunConfig
from pipeline.errors import FilteringError, PipelineError, SyncError
from pipeline.io.atomic import write_json_atomic
from pipeline.outputs import trial_dir
from pipeline.run.steps import STEPS, role, steps_for
from services.db import artifacts, capture, runs
from services.db.enums import (
    ArtifactKind,
    RunStatus,
    StepName,
    StepStatus,
    TrialKind,
    TrialStatus,
)
from services.db.tables import Artifact, Run, RunStep, Trial
from services.storage import ArtifactStore, StoredObject, artifact_key
from services.worker.context import RunContext

FINISHED_RUN = frozenset({RunStatus.DONE, RunStatus.FAILED})
_HELD = "markerflow.held_runs"


class StepNotReady(Exception):
    """An earlier step's output is not there yet (a duplicate delivery ran ahead); retried."""


class StaticPending(Exception):
    """The session's static trial is still being processed; the IK waits for its model."""

    def __init__(self, trial_name: str, run_id: int) -> None:
        super().__init__(
            f"trial {trial_name!r}: the static trial's run {run_id} has not finished yet"
        )
        self.run_id = run_id


@dataclass(frozen=True)
class Output:
    """A file a step writes in the run's work folder, and the artifact it is copied to."""

    path: Path
    kind: ArtifactKind
    key: str


def applicable_steps(
    kind: TrialKind, config: RunConfig, scaled_itself: bool = False
) -> tuple[StepName, ...]:
    """The steps a run of this kind does with its config; a dynamic run with no static trial
    to take a model from (``scaled_itself``) also scales."""
    steps = steps_for(role(kind.value, scaled_itself), config)
    return tuple(StepName(n) for s in steps for n in s.recorded)


def own_model_key(db: DbSession, run_id: int) -> str | None:
    """The storage key of the model this run scaled (a static run, or a dynamic run that
    scaled on its own standing frames), if it has one."""
    return db.scalar(
        select(Artifact.storage_key).where(
            Artifact.run_id == run_id, Artifact.kind == ArtifactKind.SCALED_OSIM
        )
    )


def output(ctx: RunContext, path: Path, kind: ArtifactKind, camera: str | None = None) -> Output:
    index = None if camera is None else ctx.camera_index[camera]
    key = artifact_key(ctx.session_id, ctx.trial_id, ctx.run_id, kind, camera_index=index)
    return Output(path, kind, key)


def work_dir(ctx: RunContext) -> Path:
    return trial_dir(ctx.out, ctx.trial)


def mark_started(path: Path) -> bool:
    """Leave a marker that a task began its step; True if one was there already (this is a
    redelivery after its worker died, or a retry). A file, since one pose step is shared by
    every camera's task and each camera needs its own."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        path.touch(exist_ok=False)
    except FileExistsError:
        return True
    return False


def write_json(path: Path, data: dict[str, Any]) -> Path:
    return write_json_atomic(path, data)


# --- reading ------------------------------------------------------------------------------

# Built once, as services.db.runs does: every task runs these twice or more, and building a
# statement and its cache key cost about as much as running it on SQLite.
_HELD_RUN = (
    select(Run)
    .where(Run.id == bindparam("run_id"))
    .options(joinedload(Run.trial), selectinload(Run.steps))
)
_REGISTERED_KEYS = select(Artifact.storage_key).where(
    Artifact.run_id == bindparam("run_id"),
    Artifact.storage_key.in_(bindparam("keys", expanding=True)),
)


def held_run(db: DbSession, run_id: int) -> Run | None:
    """The run with its trial and steps, loaded on the first call in a transaction and held
    for the rest of it. (A session keeps only weak references to rows it has not changed:
    unheld, the run and its steps were queried again by every function here.)"""
    held: dict[int, Run | None] = db.info.setdefault(_HELD, {})
    if run_id not in held:
        held[run_id] = db.scalar(_HELD_RUN, {"run_id": run_id})
    return held[run_id]


def require_run(db: DbSession, run_id: int) -> Run:
    """`held_run`, for a run that must exist (NoResultFound otherwise)."""
    run = held_run(db, run_id)
    if run is None:
        raise NoResultFound(f"run {run_id} is gone")
    return run


def run_is_finished(db: DbSession, run_id: int) -> bool:
    """True if the run is gone, done or failed: a task for it has nothing to do."""
    run = held_run(db, run_id)
    return run is None or run.status in FINISHED_RUN


def _present(db: DbSession, store: ArtifactStore, run_id: int, outs: list[Output]) -> list[bool]:
    """For each output: registered, in the store and in the work folder (one query for all)."""
    keys = set(db.scalars(_REGISTERED_KEYS, {"run_id": run_id, "keys": [o.key for o in outs]}))
    return [o.key in keys and store.exists(o.key) and o.path.is_file() for o in outs]


def outputs_exist(db: DbSession, store: ArtifactStore, run_id: int, outs: list[Output]) -> bool:
    return all(_present(db, store, run_id, outs))


def _steps(db: DbSession, run_id: int) -> dict[StepName, RunStep]:
    """The run's steps by name."""
    run = held_run(db, run_id)
    return {} if run is None else {s.name: s for s in run.steps}


def _step(db: DbSession, run_id: int, name: StepName) -> RunStep | None:
    return _steps(db, run_id).get(name)


def steps_done(db: DbSession, run_id: int, names: tuple[StepName, ...]) -> bool:
    status = {name: s.status for name, s in _steps(db, run_id).items()}
    # A run made without some step (create_run(steps=...)) has nothing to wait for there.
    return all(status.get(n, StepStatus.DONE) == StepStatus.DONE for n in names)


# --- writing ------------------------------------------------------------------------------


def begin(
    db: DbSession,
    run_id: int,
    names: tuple[StepName, ...],
    *,
    worker: str,
    redelivered: bool = False,
) -> None:
    """Mark the run running on `worker`, its trial processing, and the steps running (one more
    attempt each, also when a redelivered task finds a step still marked running; for the
    pose step, shared by the cameras' tasks, only if this camera's task began before:
    `redelivered`)."""
    run = require_run(db, run_id)
    runs.start_run(db, run, worker=worker)
    trial = run.trial
    if trial.current_run_id == run.id and trial.status != TrialStatus.PROCESSING:
        capture.set_trial_status(db, trial, TrialStatus.PROCESSING)
    steps = _steps(db, run_id)
    for name in names:
        step = steps.get(name)
        if step is None or step.status == StepStatus.DONE:
            continue
        # Entering "running" counts an attempt (runs.set_step); a step still running counts
        # one here when this is a redelivery (the pose step: when this camera's task began).
        again = step.status == StepStatus.RUNNING and (name != StepName.POSE or redelivered)
        runs.set_step(step, StepStatus.RUNNING)
        if again:
            step.attempts += 1
    db.flush()


def touch_worker(db: DbSession, run_id: int, *, worker: str) -> None:
    run = require_run(db, run_id)
    if run.status not in FINISHED_RUN:
        runs.start_run(db, run, worker=worker)


def register(
    db: DbSession, run_id: int, step: StepName, stored: list[tuple[Output, StoredObject]]
) -> None:
    for out, obj in stored:
        artifacts.upsert_artifact(
            db,
            run_id=run_id,
            step=step,
            kind=out.kind,
            storage_key=obj.key,
            size_bytes=obj.size,
            sha256=obj.sha256,
        )


def finish_steps(
    db: DbSession, run_id: int, names: tuple[StepName, ...], seconds: float | None
) -> None:
    steps = _steps(db, run_id)
    for i, name in enumerate(names):
        if name in steps:
            # Steps done together (sync, triangulation, filtering): the time goes to the main one.
            share = seconds if i == len(names) // 2 else 0.0
            runs.set_step(steps[name], StepStatus.DONE, seconds=share)
    db.flush()


def record_enhancer(db: DbSession, run_id: int, name: str, version: str) -> None:
    """The enhancer the run's enhancement step ran, in its ``model_versions``."""
    run = require_run(db, run_id)
    run.model_versions = {**run.model_versions, "enhancer": {"name": name, "version": version}}
    db.flush()


def record_trust(db: DbSession, run_id: int, trust: dict[str, Any] | None) -> None:
    """The uncertainty step's summary, served with the run (RunPublic.trust)."""
    require_run(db, run_id).trust = trust
    db.flush()


def finish_run_done(db: DbSession, run_id: int, applicable: tuple[StepName, ...]) -> None:
    """The run and (if current) its trial done. A step that does not apply to the trial's kind
    (IK of a static trial, scaling of a dynamic one) is marked done in 0 s."""
    run = require_run(db, run_id)
    for step in run.steps:
        if step.name not in applicable and step.status != StepStatus.DONE:
            runs.set_step(step, StepStatus.DONE, seconds=0.0)
    runs.finish_run(db, run)
    trial = run.trial
    if trial.current_run_id == run.id:
        capture.set_trial_status(db, trial, TrialStatus.DONE)


def record_pose_camera(
    db: DbSession,
    store: ArtifactStore,
    ctx: RunContext,
    out: Output,
    obj: StoredObject,
    seconds: float,
) -> None:
    """Register one camera's keypoints; the pose step is done once every camera's are in."""
    register(db, ctx.run_id, StepName.POSE, [(out, obj)])
    # Row lock (PostgreSQL) so two cameras finishing at once both count each other; read
    # afresh, even if this transaction had loaded the step before the lock.
    step = db.scalar(
        select(RunStep)
        .where(RunStep.run_id == ctx.run_id, RunStep.name == StepName.POSE)
        .with_for_update()
        .execution_options(populate_existing=True)
    )
    if step is None:
        return
    step.seconds = (step.seconds or 0.0) + seconds
    sync_pose_step(db, store, ctx)


def pose_outputs(ctx: RunContext) -> list[Output]:
    """Every camera's files of the per-camera step."""
    step = next(s for s in STEPS if s.per_camera)
    return [
        output(ctx, f.path(ctx.out, ctx.trial, c), ArtifactKind(f.artifact), c)
        for c in ctx.cameras
        for f in step.writes
    ]


def sync_pose_step(db: DbSession, store: ArtifactStore, ctx: RunContext) -> bool:
    """Set the pose step's progress from the cameras whose keypoints are in; True when all are."""
    outs = pose_outputs(ctx)
    have = sum(_present(db, store, ctx.run_id, outs))
    step = _step(db, ctx.run_id, StepName.POSE)
    complete = have == len(outs)
    if step is not None and step.status != StepStatus.DONE:
        if complete:
            runs.set_step(step, StepStatus.DONE)
        elif step.status == StepStatus.RUNNING:
            step.progress_pct = 100.0 * have / len(outs)
    db.flush()
    return complete


def failed_step(names: tuple[StepName, ...], exc: BaseException) -> StepName | None:
    """Which of a task's steps an error belongs to (triangulation also syncs and filters)."""
    if not names:
        return None
    if isinstance(exc, SyncError) and StepName.SYNC in names:
        return StepName.SYNC
    if isinstance(exc, FilteringError) and StepName.FILTERING in names:
        return StepName.FILTERING
    return names[len(names) // 2]


def record_failure(
    db: DbSession, run_id: int, names: tuple[StepName, ...], exc: BaseException, message: str
) -> None:
    """Fail the step the error belongs to, the run and (if it is the current run) its trial.
    Earlier steps and their artifacts stay. A failed static run also fails the session's dynamic
    runs that are still only queued: their IK could not run without its model."""
    run = held_run(db, run_id)
    if run is None or run.status in FINISHED_RUN:
        return
    error_type = type(exc).__name__
    culprit = failed_step(names, exc)
    steps = _steps(db, run_id)
    for name in names:
        step = steps.get(name)
        if step is None or step.status == StepStatus.DONE:
            continue
        if name == culprit:
            runs.set_step(step, StepStatus.FAILED, error_type=error_type, error_message=message)
        elif step.status == StepStatus.RUNNING:
            runs.set_step(step, StepStatus.PENDING)
    runs.finish_run(db, run, error_type=error_type, error_message=message)
    trial = run.trial
    if trial.current_run_id == run.id and trial.status in (
        TrialStatus.QUEUED,
        TrialStatus.PROCESSING,
    ):
        capture.set_trial_status(db, trial, TrialStatus.FAILED)
    if trial.kind == TrialKind.STATIC:
        fail_queued_dependents(db, trial, run)


def fail_queued_dependents(db: DbSession, static: Trial, run: Run) -> None:
    dynamic = db.scalars(
        select(Trial).where(
            Trial.session_id == static.session_id,
            Trial.kind == TrialKind.DYNAMIC,
            Trial.current_run_id.is_not(None),
        )
    )
    message = (
        f"the static trial {static.name!r} failed (run {run.id}: {run.error_message}); "
        "process the static trial first, then retry this run"
    )
    for trial in dynamic:
        dep = db.get_one(Run, trial.current_run_id)
        if dep.status != RunStatus.QUEUED or any(s.status != StepStatus.PENDING for s in dep.steps):
            continue
        runs.finish_run(db, dep, error_type="StaticTrialFailed", error_message=message)
        if trial.status == TrialStatus.QUEUED:
            capture.set_trial_status(db, trial, TrialStatus.FAILED)


def _own_model(db: DbSession, store: ArtifactStore, ctx: RunContext) -> Path:
    """The model this dynamic run scaled on its own standing frames (no static trial)."""
    key = own_model_key(db, ctx.run_id)
    if key is not None and store.exists(key):
        return store.path_for(key)
    scaling = _step(db, ctx.run_id, StepName.SCALING)
    if scaling is not None and scaling.status == StepStatus.RUNNING:
        raise StepNotReady(f"run {ctx.run_id}: IK needs this run's scaling done first")
    raise PipelineError(
        f"trial {ctx.trial_name!r}: session {ctx.session_id} has no static trial and this run "
        "has no scaled model (it was queued while the session had one); process the trial "
        "again to scale on its own standing frames, or add a static trial"
    )


def static_model(db: DbSession, store: ArtifactStore, ctx: RunContext) -> Path:
    """The scaled model for a dynamic trial's IK: the session's static trial's current run's,
    or, in a session with no static trial, the one this run scaled itself.

    Raises StaticPending while the static run is queued or running, PipelineError ("process
    the static trial first") when there is no such run, it failed, or it has no model.
    """
    name = ctx.trial_name
    statics = list(
        db.scalars(
            select(Trial)
            .where(Trial.session_id == ctx.session_id, Trial.kind == TrialKind.STATIC)
            .order_by(Trial.id)
        )
    )
    if not statics:
        return _own_model(db, store, ctx)
    if len(statics) > 1:
        raise PipelineError(
            f"trial {name!r}: session {ctx.session_id} has {len(statics)} static trials "
            f"({', '.join(repr(t.name) for t in statics)}); keep one"
        )
    static = statics[0]
    run = db.get(Run, static.current_run_id) if static.current_run_id else None
    if run is None:
        raise PipelineError(
            f"trial {name!r}: the static trial {static.name!r} has not been processed; "
            "process the static trial first"
        )
    if run.status in (RunStatus.QUEUED, RunStatus.RUNNING):
        raise StaticPending(name, run.id)
    if run.status == RunStatus.FAILED:
        raise PipelineError(
            f"trial {name!r}: the static trial {static.name!r} failed (run {run.id}: "
            f"{run.error_message}); process the static trial first"
        )
    key = own_model_key(db, run.id)
    if key is None or not store.exists(key):
        raise PipelineError(
            f"trial {name!r}: the static trial {static.name!r}'s run {run.id} has no scaled "
            "model; process the static trial first"
        )
    return store.path_for(key)
