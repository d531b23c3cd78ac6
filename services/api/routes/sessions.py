"""Capture sessions: a subject, a calibration, and the trials recorded with it."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response, status
from fastapi.responses import StreamingResponse
from sqlalchemy import exists, select

from services.api.calibration_check import validate_calibration
from services.api.cleanup import delete_prefix, session_prefix
from services.api.deps import (
    CurrentUser,
    DbSessionDep,
    OwnedSession,
    PagingDep,
    StoreDep,
    db_call,
)
from services.api.download import session_zip_entries, stream_zip
from services.api.errors import ApiError
from services.api.processing import BUSY
from services.api.responses import commit_response
from services.api.schemas.common import CreatedAfter, CreatedBefore, Page, QueryId
from services.api.schemas.sessions import SessionCreate, SessionPublic, SessionUpdate
from services.db import capture
from services.db.tables import CaptureSession, Trial

router = APIRouter(prefix="/sessions", tags=["sessions"])


@router.get("", response_model=Page[SessionPublic])
async def list_sessions(
    request: Request,
    user: CurrentUser,
    db: DbSessionDep,
    paging: PagingDep,
    subject_id: Annotated[QueryId | None, Query()] = None,
    created_after: CreatedAfter = None,
    created_before: CreatedBefore = None,
) -> Page[SessionPublic]:
    page = await db_call(
        request,
        capture.list_sessions,
        db,
        owner_id=user.id,
        subject_id=subject_id,
        created_after=created_after,
        created_before=created_before,
        offset=paging.offset,
        limit=paging.limit,
    )
    return Page(data=[SessionPublic.model_validate(s) for s in page.data], count=page.count)


@router.post("", response_model=SessionPublic, status_code=status.HTTP_201_CREATED)
def create_session(body: SessionCreate, user: CurrentUser, db: DbSessionDep) -> Response:
    """The calibration, if given, is checked camera by camera (422 naming camera and field)."""
    calibration = None if body.calibration is None else validate_calibration(body.calibration)
    session = capture.create_session(
        db, owner_id=user.id, subject_id=body.subject_id, calibration=calibration
    )
    return commit_response(db, SessionPublic, session, status.HTTP_201_CREATED)


@router.get("/{session_id}", response_model=SessionPublic)
async def read_session(session: OwnedSession) -> CaptureSession:
    return session


@router.patch("/{session_id}", response_model=SessionPublic)
def update_session(body: SessionUpdate, session: OwnedSession, db: DbSessionDep) -> Response:
    capture.set_calibration(db, session, validate_calibration(body.calibration))
    return commit_response(db, SessionPublic, session)


@router.delete("/{session_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_session(session: OwnedSession, db: DbSessionDep, store: StoreDep) -> Response:
    """Deletes the session's trials, uploads, runs and files; refused while one is running."""
    busy = select(Trial.id).where(Trial.session_id == session.id, Trial.status.in_(BUSY))
    if db.scalar(select(exists(busy))):
        raise ApiError(
            status.HTTP_409_CONFLICT, "status", f"session {session.id} has queued trials"
        )
    session_id = session.id
    db.delete(session)
    db.commit()
    delete_prefix(store, session_prefix(session_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get(
    "/{session_id}/download",
    response_class=StreamingResponse,
    responses={200: {"content": {"application/zip": {}}}},
)
def download_session(session: OwnedSession, db: DbSessionDep, store: StoreDep) -> StreamingResponse:
    """A zip laid out like OpenCap's download, from each trial's current run:
    `MarkerData/<trial>.trc`, `MarkerData/<trial>_keypoints.trc`,
    `OpenSimData/Model/<trial>_scaled.osim`, `OpenSimData/Kinematics/<trial>.mot`,
    `CalibrationData/calibration.json`, `Reports/<trial>_report.json` and `manifest.json`."""
    entries = session_zip_entries(db, store, session)
    return StreamingResponse(
        stream_zip(store, entries),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="session_{session.id}.zip"'},
    )
