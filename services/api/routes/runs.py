"""Runs: processing a trial (or a whole session), following its steps, retrying it."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Query, Request, status
from sqlalchemy import select
from sqlalchemy.orm import Session

from pipeline.report import TrialReport, read_report
from services.api.deps import (
    CurrentUser,
    DbSessionDep,
    DispatcherDep,
    OwnedRun,
    OwnedSession,
    OwnedTrial,
    PagingDep,
    StoreDep,
    db_call,
)
from services.api.errors import ApiError
from services.api.processing import (
    dispatch_runs,
    lock_trial,
    not_ready_reason,
    queue_trial,
    requeue,
    require_models,
    resolve_settings,
    session_cameras,
)
from services.api.schemas.common import CreatedAfter, CreatedBefore, Page, QueryId
from services.api.schemas.runs import RunOverrides, RunPublic, RunQueued
from services.db import runs
from services.db.enums import ArtifactKind, RunStatus
from services.db.tables import Artifact, Run, Trial
from services.storage import ArtifactStore

router = APIRouter(tags=["runs"])

OverridesBody = Annotated[RunOverrides | None, Body()]


def _queued(run: Run, task_id: str) -> RunQueued:
    return RunQueued(**RunPublic.model_validate(run).model_dump(), task_id=task_id)


def _queue(db: Session, store: ArtifactStore, trial: Trial, overrides: RunOverrides) -> Run:
    settings, model_versions = resolve_settings(overrides, session_cameras(trial))
    lock_trial(db, trial)
    reason = not_ready_reason(db, trial, settings["selection"]["cameras"])
    if reason is not None:
        raise ApiError(status.HTTP_409_CONFLICT, "status", reason)
    require_models(db, trial, settings)
    return queue_trial(db, store, trial, settings=settings, model_versions=model_versions)


@router.post(
    "/trials/{trial_id}/process", response_model=RunQueued, status_code=status.HTTP_202_ACCEPTED
)
def process_trial(
    trial: OwnedTrial,
    db: DbSessionDep,
    store: StoreDep,
    dispatcher: DispatcherDep,
    body: OverridesBody = None,
) -> RunQueued:
    """Queue a new run of the trial (made its current run now; older runs are kept).
    409 while the trial is queued or processing, or lacks an upload for a camera."""
    run = _queue(db, store, trial, body or RunOverrides())
    db.commit()
    task_ids = dispatch_runs(db, dispatcher, [run])
    return _queued(run, task_ids[run.id])


@router.post(
    "/sessions/{session_id}/process",
    response_model=Page[RunQueued],
    status_code=status.HTTP_202_ACCEPTED,
)
def process_session(
    session: OwnedSession,
    db: DbSessionDep,
    store: StoreDep,
    dispatcher: DispatcherDep,
    body: OverridesBody = None,
) -> Page[RunQueued]:
    """Queue a run of every trial of the session, or none (409) if any trial is not ready."""
    overrides = body or RunOverrides()
    trials = list(
        db.scalars(select(Trial).where(Trial.session_id == session.id).order_by(Trial.id))
    )
    if not trials:
        raise ApiError(
            status.HTTP_409_CONFLICT, "session_id", f"session {session.id} has no trials"
        )
    queued = [_queue(db, store, trial, overrides) for trial in trials]
    db.commit()
    task_ids = dispatch_runs(db, dispatcher, queued)
    data = [_queued(run, task_ids[run.id]) for run in queued]
    return Page(data=data, count=len(data))


@router.get("/runs", response_model=Page[RunPublic])
async def list_runs(
    request: Request,
    user: CurrentUser,
    db: DbSessionDep,
    paging: PagingDep,
    trial_id: Annotated[QueryId | None, Query()] = None,
    batch_id: Annotated[QueryId | None, Query()] = None,
    status_: Annotated[RunStatus | None, Query(alias="status")] = None,
    created_after: CreatedAfter = None,
    created_before: CreatedBefore = None,
) -> Page[RunPublic]:
    """The user's runs, newest first, e.g. `?status=failed` or `?batch_id=3`."""
    page = await db_call(
        request,
        runs.list_runs,
        db,
        owner_id=user.id,
        trial_id=trial_id,
        batch_id=batch_id,
        status=status_,
        created_after=created_after,
        created_before=created_before,
        offset=paging.offset,
        limit=paging.limit,
    )
    data = [RunPublic.model_validate(run) for run in page.data]
    return Page(data=data, count=page.count)


@router.get("/runs/{run_id}", response_model=RunPublic)
async def read_run(run: OwnedRun) -> Run:
    """The run's status and each step's status, progress, seconds and error."""
    return run


@router.get(
    "/runs/{run_id}/report",
    response_model=TrialReport,
    response_model_exclude_unset=True,  # the document as written, as the artifact holds it
    responses={404: {"description": "the run has no report yet (it has not finished)"}},
)
def read_run_report(run: OwnedRun, db: DbSessionDep, store: StoreDep) -> TrialReport:
    """The finished run's report (pipeline.report's one schema, as `markerflow process`
    writes it): each step's result, seconds, versions and the whole config."""
    key = db.scalar(
        select(Artifact.storage_key).where(
            Artifact.run_id == run.id, Artifact.kind == ArtifactKind.REPORT_JSON
        )
    )
    if key is None or not store.exists(key):
        raise ApiError(
            status.HTTP_404_NOT_FOUND, "run_id", f"run {run.id} has no report yet ({run.status})"
        )
    return read_report(store.path_for(key))


@router.get("/trials/{trial_id}/runs", response_model=Page[RunPublic])
async def list_trial_runs(
    request: Request,
    trial: OwnedTrial,
    user: CurrentUser,
    db: DbSessionDep,
    paging: PagingDep,
    status_: Annotated[RunStatus | None, Query(alias="status")] = None,
    created_after: CreatedAfter = None,
    created_before: CreatedBefore = None,
) -> Page[RunPublic]:
    """The trial's runs, newest first (GET /runs?trial_id=..., after the ownership check)."""
    return await list_runs(
        request,
        user,
        db,
        paging,
        trial_id=trial.id,
        status_=status_,
        created_after=created_after,
        created_before=created_before,
    )


@router.post("/runs/{run_id}/retry", response_model=RunQueued, status_code=status.HTTP_202_ACCEPTED)
def retry_run(run: OwnedRun, db: DbSessionDep, dispatcher: DispatcherDep) -> RunQueued:
    """Queue a failed run again with the same settings; the worker resumes from its first
    step that is not done. Only the trial's current run can be retried (409 otherwise)."""
    requeue(db, run)
    db.commit()
    task_ids = dispatch_runs(db, dispatcher, [run])
    return _queued(run, task_ids[run.id])
