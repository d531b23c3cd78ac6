"""Runs of the pipeline over a trial, and the status of each of their steps."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session, joinedload, selectinload

from services.db.base import utcnow
from services.db.enums import RunStatus, StepName, StepStatus, check_run_transition
from services.db.errors import FieldValidationError, NotFoundError
from services.db.paging import Page, created_between, paginate
from services.db.tables import CaptureSession, Run, RunStep, Trial

ALL_STEPS: tuple[StepName, ...] = tuple(StepName)


def canonical_json(value: Any) -> str:
    """Key-sorted, whitespace-free JSON; NaN/inf are refused so equal configs hash equal."""
    return json.dumps(
        value, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )


def settings_hash(settings: Mapping[str, Any]) -> str:
    try:
        text = canonical_json(settings)
    except (TypeError, ValueError) as exc:
        raise FieldValidationError("settings", f"not JSON-serialisable: {exc}") from exc
    return hashlib.sha256(text.encode()).hexdigest()


def create_run(
    db: Session,
    trial: Trial,
    *,
    pipeline_version: str,
    model_versions: Mapping[str, Any],
    settings: Mapping[str, Any],
    batch_id: int | None = None,
    steps: Iterable[StepName] = ALL_STEPS,
    make_current: bool = True,
) -> Run:
    """A queued run with one pending RunStep per step, optionally made the trial's current run.

    `settings` is the fully resolved pipeline config; it is stored with its hash.
    """
    step_names = list(dict.fromkeys(steps))
    if not step_names:
        raise FieldValidationError("steps", "a run needs at least one step")
    run = Run(
        trial_id=trial.id,
        batch_id=batch_id,
        pipeline_version=pipeline_version,
        model_versions=dict(model_versions),
        settings=dict(settings),
        settings_hash=settings_hash(settings),
        steps=[RunStep(name=name) for name in step_names],
    )
    db.add(run)
    db.flush()
    if make_current:
        set_current_run(db, trial, run)
    return run


def set_current_run(db: Session, trial: Trial, run: Run) -> Trial:
    if run.trial_id != trial.id:
        raise FieldValidationError("run_id", f"run {run.id} belongs to trial {run.trial_id}")
    trial.current_run_id = run.id
    db.flush()
    return trial


# Built once: building a statement and its cache key cost more than running it.
_OWNED_RUN = (
    select(Run)
    .join(Trial, Run.trial_id == Trial.id)
    .join(CaptureSession, Trial.session_id == CaptureSession.id)
    .where(Run.id == bindparam("run_id"), CaptureSession.owner_id == bindparam("owner_id"))
    # Its few steps in the same query: every reader of a run shows them.
    .options(joinedload(Run.steps))
)


def get_owned_run(db: Session, *, owner_id: int, run_id: int) -> Run | None:
    """The run with its steps, or None if it does not exist or its trial is someone else's
    (answer 404)."""
    result = db.scalars(_OWNED_RUN, {"run_id": run_id, "owner_id": owner_id})
    return result.unique().one_or_none()


def list_runs(
    db: Session,
    *,
    owner_id: int,
    trial_id: int | None = None,
    batch_id: int | None = None,
    status: RunStatus | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    offset: int = 0,
    limit: int = 100,
) -> Page[Run]:
    stmt = (
        select(Run)
        .join(Trial, Run.trial_id == Trial.id)
        .join(CaptureSession, Trial.session_id == CaptureSession.id)
        .where(CaptureSession.owner_id == owner_id)
    )
    if trial_id is not None:
        stmt = stmt.where(Run.trial_id == trial_id)
    if batch_id is not None:
        stmt = stmt.where(Run.batch_id == batch_id)
    if status is not None:
        stmt = stmt.where(Run.status == status)
    stmt = created_between(
        stmt, Run.created_at, created_after=created_after, created_before=created_before
    )
    stmt = stmt.order_by(Run.created_at.desc(), Run.id.desc())
    # The page's steps in one more query (every reader of a run shows them).
    return paginate(db, stmt.options(selectinload(Run.steps)), offset=offset, limit=limit)


def start_run(db: Session, run: Run, *, worker: str) -> Run:
    """Mark the run running on `worker` (hostname/pid). A redelivered task may call it again."""
    check_run_transition(run.status, RunStatus.RUNNING)
    if run.status != RunStatus.RUNNING or run.started_at is None:
        run.started_at = utcnow()
    run.status = RunStatus.RUNNING
    run.worker = worker
    db.flush()
    return run


def finish_run(
    db: Session,
    run: Run,
    *,
    error_type: str | None = None,
    error_message: str | None = None,
) -> Run:
    """Mark the run done, or failed when `error_type` is given (a typed error's class name)."""
    target = RunStatus.FAILED if error_type is not None else RunStatus.DONE
    check_run_transition(run.status, target)
    run.status = target
    run.finished_at = utcnow()
    run.error_type = error_type
    run.error_message = error_message
    db.flush()
    return run


def get_step(db: Session, *, run_id: int, name: StepName) -> RunStep | None:
    return db.scalar(select(RunStep).where(RunStep.run_id == run_id, RunStep.name == name))


def update_step(
    db: Session,
    *,
    run_id: int,
    name: StepName,
    status: StepStatus,
    progress_pct: float | None = None,
    seconds: float | None = None,
    error_type: str | None = None,
    error_message: str | None = None,
) -> RunStep:
    """Record a step's progress (see `set_step`), finding it by run and name."""
    step = get_step(db, run_id=run_id, name=name)
    if step is None:
        raise NotFoundError("step", f"{run_id}/{name.value}")
    set_step(
        step,
        status,
        progress_pct=progress_pct,
        seconds=seconds,
        error_type=error_type,
        error_message=error_message,
    )
    db.flush()
    return step


def set_step(
    step: RunStep,
    status: StepStatus,
    *,
    progress_pct: float | None = None,
    seconds: float | None = None,
    error_type: str | None = None,
    error_message: str | None = None,
) -> RunStep:
    """Record a step's progress on a loaded step (the caller flushes). Entering `running`
    counts an attempt and clears old errors; `done` sets progress to 100."""
    if progress_pct is not None and not (math.isfinite(progress_pct) and 0 <= progress_pct <= 100):
        raise FieldValidationError("progress_pct", f"must be 0-100, got {progress_pct}")
    if seconds is not None and not (math.isfinite(seconds) and seconds >= 0):
        raise FieldValidationError("seconds", f"must be >= 0, got {seconds}")

    if status == StepStatus.RUNNING and step.status != StepStatus.RUNNING:
        step.attempts += 1
        step.error_type = None
        step.error_message = None
        step.progress_pct = 0.0
    step.status = status
    if status == StepStatus.DONE:
        step.progress_pct = 100.0
    elif progress_pct is not None:
        step.progress_pct = progress_pct
    if seconds is not None:
        step.seconds = seconds
    if status == StepStatus.FAILED:
        step.error_type = error_type
        step.error_message = error_message
    return step


def requeue_run(db: Session, run: Run) -> Run:
    """Queue a failed run again (a retry) with the same settings.

    Done steps keep their status and artifacts; failed or interrupted (running) steps go back
    to pending, so a worker resumes from the first step that is not done.
    """
    check_run_transition(run.status, RunStatus.QUEUED)
    run.status = RunStatus.QUEUED
    run.worker = None
    run.started_at = None
    run.finished_at = None
    run.error_type = None
    run.error_message = None
    for step in run.steps:
        if step.status in (StepStatus.FAILED, StepStatus.RUNNING):
            step.status = StepStatus.PENDING
            step.progress_pct = 0.0
            step.error_type = None
            step.error_message = None
    db.flush()
    return run
