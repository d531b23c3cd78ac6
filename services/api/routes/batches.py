"""Batches: run many trials again with one filter and one set of settings.

Each matched trial that is ready gets a new Run, which becomes its current run at once
(as for `POST /trials/{id}/process`), and the trial is queued; older runs and their
artifacts stay. Trials that are busy or lack uploads are skipped and reported.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, status
from sqlalchemy import exists, select
from sqlalchemy.orm import Session

from services.api.deps import (
    CurrentUser,
    DbSessionDep,
    DispatcherDep,
    Paging,
    PagingDep,
    StoreDep,
    VisibleBatch,
    db_call,
    require_admin_for,
)
from services.api.errors import ApiError
from services.api.processing import (
    check_enhancer,
    dispatch_runs,
    lock_trial,
    not_ready_reason,
    queue_trial,
    resolve_settings,
    session_cameras,
)
from services.api.schemas.batches import (
    BatchCreate,
    BatchCreated,
    BatchFilter,
    BatchPublic,
    SkippedTrial,
)
from services.api.schemas.common import Page
from services.db import batches
from services.db.paging import created_between, paginate
from services.db.tables import Batch, CaptureSession, Run, Trial, User

router = APIRouter(prefix="/batches", tags=["batches"])

MAX_BATCH_TRIALS = 5000


def _public(db: Session, batch: Batch, **extra: Any) -> dict[str, Any]:
    counts = batches.batch_status_counts(db, batch_id=batch.id)
    return {
        "id": batch.id,
        "owner_id": batch.owner_id,
        "filter": batch.filter,
        "settings": batch.settings,
        "created_at": batch.created_at,
        "run_count": sum(counts.values()),
        "counts": counts,
        **extra,
    }


def _check_visible(
    db: Session, model: type[CaptureSession] | type[Trial], ids: list[int], owner_id: int | None
) -> None:
    """404 naming the first id in `ids` that does not exist or is not the owner's."""
    stmt = select(model.id).where(model.id.in_(ids))
    if owner_id is not None:
        if model is Trial:
            stmt = stmt.join(CaptureSession, Trial.session_id == CaptureSession.id)
        stmt = stmt.where(CaptureSession.owner_id == owner_id)
    found = set(db.scalars(stmt))
    for entity_id in ids:
        if entity_id not in found:
            entity = "session" if model is CaptureSession else "trial"
            raise ApiError(
                status.HTTP_404_NOT_FOUND, f"filter.{entity}_ids", f"{entity} {entity_id} not found"
            )


def matching_trials(db: Session, f: BatchFilter, owner_id: int | None) -> list[Trial]:
    """Trials matching every criterion of `f`, of `owner_id` (None: every user's)."""
    stmt = select(Trial).join(CaptureSession, Trial.session_id == CaptureSession.id)
    if owner_id is not None:
        stmt = stmt.where(CaptureSession.owner_id == owner_id)
    if f.session_ids:
        stmt = stmt.where(Trial.session_id.in_(f.session_ids))
    if f.trial_ids:
        stmt = stmt.where(Trial.id.in_(f.trial_ids))
    stmt = created_between(
        stmt, Trial.created_at, created_after=f.created_after, created_before=f.created_before
    )
    if f.enhancer is not None:
        # The enhancer that ran (the worker records what 'auto' resolved to), not the one asked.
        made_with = (Run.trial_id == Trial.id) & (
            Run.model_versions[("enhancer", "name")].as_string() == f.enhancer
        )
        stmt = stmt.where(exists().where(made_with))
    return list(db.scalars(stmt.order_by(Trial.id).limit(MAX_BATCH_TRIALS + 1)))


@router.post("", response_model=BatchCreated, status_code=status.HTTP_201_CREATED)
def create_batch(
    body: BatchCreate,
    user: CurrentUser,
    db: DbSessionDep,
    store: StoreDep,
    dispatcher: DispatcherDep,
) -> BatchCreated:
    """Queue a new run for every ready trial the filter matches. `filter.enhancer` matches
    trials with any run made with that enhancer; `all_users` (admins) looks past ownership."""
    if body.all_users:
        require_admin_for(user, "all_users")
    f = body.filter
    if not f.model_dump(exclude_none=True):
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT, "filter", "give at least one criterion"
        )
    if body.settings.enhancer is not None and body.settings.enhancer.model is not None:
        check_enhancer(body.settings.enhancer.model, "settings.enhancer.model")
    owner_id = None if body.all_users else user.id
    if f.session_ids:
        _check_visible(db, CaptureSession, f.session_ids, owner_id)
    if f.trial_ids:
        _check_visible(db, Trial, f.trial_ids, owner_id)
    trials = matching_trials(db, f, owner_id)
    if len(trials) > MAX_BATCH_TRIALS:
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "filter",
            f"matches more than {MAX_BATCH_TRIALS} trials; narrow it",
        )

    batch = batches.create_batch(
        db,
        owner_id=user.id,
        filter={**f.model_dump(mode="json", exclude_none=True), "all_users": body.all_users},
        settings=body.settings.model_dump(mode="json", exclude_unset=True),
    )
    queued: list[Run] = []
    skipped: list[SkippedTrial] = []
    for trial in trials:
        try:
            settings, versions = resolve_settings(
                body.settings, session_cameras(trial), field_prefix="settings."
            )
        except ApiError as exc:
            skipped.append(SkippedTrial(trial_id=trial.id, reason=exc.message))
            continue
        lock_trial(db, trial)
        reason = not_ready_reason(db, trial, settings["selection"]["cameras"])
        if reason is not None:
            skipped.append(SkippedTrial(trial_id=trial.id, reason=reason))
            continue
        queued.append(
            queue_trial(
                db, store, trial, settings=settings, model_versions=versions, batch_id=batch.id
            )
        )
    if not queued:
        reasons = "; ".join(s.reason for s in skipped[:5]) or "no trial matches"
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT, "filter", f"no trial can be queued: {reasons}"
        )
    db.commit()
    dispatch_runs(db, dispatcher, queued)
    return BatchCreated(**_public(db, batch, skipped=skipped))


def _page(db: Session, user: User, paging: Paging, all_users: bool) -> Page[BatchPublic]:
    if all_users:
        stmt = select(Batch).order_by(Batch.created_at.desc(), Batch.id.desc())
        page = paginate(db, stmt, offset=paging.offset, limit=paging.limit)
    else:
        page = batches.list_batches(db, owner_id=user.id, offset=paging.offset, limit=paging.limit)
    data = [BatchPublic(**_public(db, batch)) for batch in page.data]
    return Page(data=data, count=page.count)


@router.get("", response_model=Page[BatchPublic])
async def list_batches(
    request: Request,
    user: CurrentUser,
    db: DbSessionDep,
    paging: PagingDep,
    all_users: Annotated[bool, Query(description="admins only: every user's batches")] = False,
) -> Page[BatchPublic]:
    if all_users:
        require_admin_for(user, "all_users")
    return await db_call(request, _page, db, user, paging, all_users)


@router.get("/{batch_id}", response_model=BatchPublic)
async def read_batch(request: Request, batch: VisibleBatch, db: DbSessionDep) -> BatchPublic:
    """The batch with its runs counted by status."""
    return BatchPublic(**await db_call(request, _public, db, batch))
