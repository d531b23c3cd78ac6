"""Trials: one recording (static or dynamic) within a session."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status

from services.api.cleanup import delete_prefix
from services.api.deps import CurrentUser, DbSessionDep, OwnedTrial, PagingDep, StoreDep, db_call
from services.api.errors import ApiError, not_found
from services.api.processing import BUSY
from services.api.responses import commit_response
from services.api.schemas.common import CreatedAfter, CreatedBefore, Page, QueryId
from services.api.schemas.trials import TrialCreate, TrialPublic, TrialUpdate
from services.db import capture
from services.db.enums import TrialKind, TrialStatus
from services.db.tables import Trial
from services.storage import trial_prefix

router = APIRouter(prefix="/trials", tags=["trials"])


def _not_busy(trial: Trial) -> None:
    if trial.status in BUSY:
        raise ApiError(
            status.HTTP_409_CONFLICT, "status", f"trial {trial.id} is {trial.status.value}"
        )


@router.get("", response_model=Page[TrialPublic])
async def list_trials(
    request: Request,
    user: CurrentUser,
    db: DbSessionDep,
    paging: PagingDep,
    session_id: Annotated[QueryId | None, Query()] = None,
    status_: Annotated[TrialStatus | None, Query(alias="status")] = None,
    kind: Annotated[TrialKind | None, Query()] = None,
    created_after: CreatedAfter = None,
    created_before: CreatedBefore = None,
) -> Page[TrialPublic]:
    page = await db_call(
        request,
        capture.list_trials,
        db,
        owner_id=user.id,
        session_id=session_id,
        status=status_,
        kind=kind,
        created_after=created_after,
        created_before=created_before,
        offset=paging.offset,
        limit=paging.limit,
    )
    return Page(data=[TrialPublic.model_validate(t) for t in page.data], count=page.count)


@router.post("", response_model=TrialPublic, status_code=status.HTTP_201_CREATED)
def create_trial(body: TrialCreate, user: CurrentUser, db: DbSessionDep) -> Response:
    session = capture.get_owned_session(db, owner_id=user.id, session_id=body.session_id)
    if session is None:
        raise not_found("session", body.session_id)
    trial = capture.create_trial(db, session, name=body.name, kind=body.kind)
    return commit_response(db, TrialPublic, trial, status.HTTP_201_CREATED)


@router.get("/{trial_id}", response_model=TrialPublic)
async def read_trial(trial: OwnedTrial) -> Trial:
    return trial


@router.patch("/{trial_id}", response_model=TrialPublic)
def update_trial(body: TrialUpdate, trial: OwnedTrial, db: DbSessionDep) -> Response:
    name = body.name.strip()
    if not name:
        raise ApiError(status.HTTP_422_UNPROCESSABLE_CONTENT, "name", "must be 1-200 characters")
    trial.name = name
    return commit_response(db, TrialPublic, trial)


@router.delete("/{trial_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_trial(trial: OwnedTrial, db: DbSessionDep, store: StoreDep) -> Response:
    """Deletes the trial with its uploads, runs and files; refused while it is queued."""
    _not_busy(trial)
    prefix = trial_prefix(trial.session_id, trial.id)
    db.delete(trial)
    db.commit()
    delete_prefix(store, prefix)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
