"""Subjects: the people captured, with the height and mass that scaling needs."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status
from sqlalchemy import exists, select

from services.api.deps import CurrentUser, DbSessionDep, OwnedSubject, PagingDep, db_call
from services.api.errors import ApiError
from services.api.responses import commit_response
from services.api.schemas.common import Page
from services.api.schemas.subjects import SubjectCreate, SubjectPublic, SubjectUpdate
from services.db import subjects
from services.db.tables import CaptureSession, Subject

router = APIRouter(prefix="/subjects", tags=["subjects"])


@router.get("", response_model=Page[SubjectPublic])
async def list_subjects(
    request: Request, user: CurrentUser, db: DbSessionDep, paging: PagingDep
) -> Page[SubjectPublic]:
    list_ = subjects.list_subjects
    page = await db_call(
        request, list_, db, owner_id=user.id, offset=paging.offset, limit=paging.limit
    )
    return Page(data=[SubjectPublic.model_validate(s) for s in page.data], count=page.count)


@router.post("", response_model=SubjectPublic, status_code=status.HTTP_201_CREATED)
def create_subject(body: SubjectCreate, user: CurrentUser, db: DbSessionDep) -> Response:
    subject = subjects.create_subject(db, owner_id=user.id, **body.model_dump())
    return commit_response(db, SubjectPublic, subject, status.HTTP_201_CREATED)


@router.get("/{subject_id}", response_model=SubjectPublic)
async def read_subject(subject: OwnedSubject) -> Subject:
    return subject


@router.patch("/{subject_id}", response_model=SubjectPublic)
def update_subject(body: SubjectUpdate, subject: OwnedSubject, db: DbSessionDep) -> Response:
    subjects.update_subject(db, subject, **body.model_dump(exclude_unset=True))
    return commit_response(db, SubjectPublic, subject)


@router.delete("/{subject_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_subject(subject: OwnedSubject, db: DbSessionDep) -> Response:
    """Refused (409) while sessions still belong to the subject."""
    if db.scalar(select(exists().where(CaptureSession.subject_id == subject.id))):
        raise ApiError(
            status.HTTP_409_CONFLICT,
            "subject_id",
            f"subject {subject.id} still has sessions; delete them first",
        )
    db.delete(subject)
    db.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
