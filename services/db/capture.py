"""Capture sessions, their trials, and the per-camera uploads of each trial."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session, selectinload

from services.db.base import utcnow
from services.db.enums import TrialKind, TrialStatus, UploadKind, check_trial_transition
from services.db.errors import FieldValidationError, NotFoundError
from services.db.paging import Page, created_between, paginate
from services.db.subjects import get_owned_subject
from services.db.tables import CaptureSession, Trial, Upload

SHA256_HEX_DIGITS = frozenset("0123456789abcdef")


def _check_text(field: str, value: str, max_len: int) -> str:
    value = value.strip()
    if not value or len(value) > max_len or "\x00" in value:
        raise FieldValidationError(field, f"must be 1-{max_len} characters")
    return value


# --- sessions -----------------------------------------------------------------------------


def create_session(
    db: Session, *, owner_id: int, subject_id: int, calibration: dict[str, Any] | None = None
) -> CaptureSession:
    """Raises NotFoundError if the subject is not the owner's."""
    if get_owned_subject(db, owner_id=owner_id, subject_id=subject_id) is None:
        raise NotFoundError("subject", subject_id)
    session = CaptureSession(owner_id=owner_id, subject_id=subject_id, calibration=calibration)
    db.add(session)
    db.flush()
    return session


def get_owned_session(db: Session, *, owner_id: int, session_id: int) -> CaptureSession | None:
    """The session, or None if it does not exist or belongs to someone else (answer 404)."""
    session = db.get(CaptureSession, session_id)
    if session is None or session.owner_id != owner_id:
        return None
    return session


def set_calibration(
    db: Session, session: CaptureSession, calibration: dict[str, Any]
) -> CaptureSession:
    # Assign a new dict: in-place edits of a JSON column are not tracked.
    session.calibration = dict(calibration)
    db.flush()
    return session


def list_sessions(
    db: Session,
    *,
    owner_id: int,
    subject_id: int | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    offset: int = 0,
    limit: int = 100,
) -> Page[CaptureSession]:
    stmt = select(CaptureSession).where(CaptureSession.owner_id == owner_id)
    if subject_id is not None:
        stmt = stmt.where(CaptureSession.subject_id == subject_id)
    stmt = created_between(
        stmt, CaptureSession.created_at, created_after=created_after, created_before=created_before
    )
    stmt = stmt.order_by(CaptureSession.created_at.desc(), CaptureSession.id.desc())
    return paginate(db, stmt, offset=offset, limit=limit)


# --- trials -------------------------------------------------------------------------------


def create_trial(db: Session, session: CaptureSession, *, name: str, kind: TrialKind) -> Trial:
    """A new trial in `session`, which the caller has already checked is the user's."""
    trial = Trial(session_id=session.id, name=_check_text("name", name, 200), kind=kind)
    db.add(trial)
    db.flush()
    return trial


# Built once: building a statement and its cache key cost more than running it.
_OWNED_TRIAL = (
    select(Trial)
    .join(CaptureSession, Trial.session_id == CaptureSession.id)
    .where(Trial.id == bindparam("trial_id"), CaptureSession.owner_id == bindparam("owner_id"))
)


def get_owned_trial(db: Session, *, owner_id: int, trial_id: int) -> Trial | None:
    """The trial, or None if it does not exist or its session is someone else's (answer 404)."""
    return db.scalar(_OWNED_TRIAL, {"trial_id": trial_id, "owner_id": owner_id})


def list_trials(
    db: Session,
    *,
    owner_id: int,
    session_id: int | None = None,
    status: TrialStatus | None = None,
    kind: TrialKind | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    offset: int = 0,
    limit: int = 100,
) -> Page[Trial]:
    stmt = (
        select(Trial)
        .join(CaptureSession, Trial.session_id == CaptureSession.id)
        .where(CaptureSession.owner_id == owner_id)
        .options(selectinload(Trial.current_run))  # its trust, in one more query per page
    )
    if session_id is not None:
        stmt = stmt.where(Trial.session_id == session_id)
    if status is not None:
        stmt = stmt.where(Trial.status == status)
    if kind is not None:
        stmt = stmt.where(Trial.kind == kind)
    stmt = created_between(
        stmt, Trial.created_at, created_after=created_after, created_before=created_before
    )
    stmt = stmt.order_by(Trial.created_at.desc(), Trial.id.desc())
    return paginate(db, stmt, offset=offset, limit=limit)


def set_trial_status(db: Session, trial: Trial, status: TrialStatus) -> Trial:
    """Move the trial along its life cycle; IllegalTransitionError if the step is not allowed."""
    check_trial_transition(trial.status, status)
    trial.status = status
    db.flush()
    return trial


# --- uploads ------------------------------------------------------------------------------


def add_upload(
    db: Session,
    trial: Trial,
    *,
    camera: str,
    kind: UploadKind,
    filename: str,
    storage_key: str,
    size_bytes: int,
    sha256: str,
    fps: float | None = None,
    frame_count: int | None = None,
    width: int | None = None,
    height: int | None = None,
) -> tuple[Upload, str | None]:
    """Record the stored file for one camera of the trial.

    A second upload for the same camera replaces the first; the replaced object's storage
    key is returned so the caller can delete it once the transaction commits.
    """
    camera = _check_text("camera", camera, 64)
    filename = _check_text("filename", filename, 255)
    if size_bytes < 0:
        raise FieldValidationError("size_bytes", f"must be >= 0, got {size_bytes}")
    if len(sha256) != 64 or not set(sha256) <= SHA256_HEX_DIGITS:
        raise FieldValidationError("sha256", "must be 64 lowercase hex digits")
    if fps is not None and not fps > 0:
        raise FieldValidationError("fps", f"must be > 0, got {fps}")
    for field, value in (("frame_count", frame_count), ("width", width), ("height", height)):
        if value is not None and value <= 0:
            raise FieldValidationError(field, f"must be > 0, got {value}")

    values = {
        "kind": kind,
        "filename": filename,
        "storage_key": storage_key,
        "size_bytes": size_bytes,
        "sha256": sha256,
        "fps": fps,
        "frame_count": frame_count,
        "width": width,
        "height": height,
    }
    upload = db.scalar(select(Upload).where(Upload.trial_id == trial.id, Upload.camera == camera))
    replaced_key: str | None = None
    if upload is None:
        upload = Upload(trial_id=trial.id, camera=camera, **values)
        db.add(upload)
    else:
        if upload.storage_key != storage_key:
            replaced_key = upload.storage_key
        for attr, value in values.items():
            setattr(upload, attr, value)
        upload.created_at = utcnow()
    db.flush()
    return upload, replaced_key


def list_uploads(db: Session, *, trial_id: int) -> list[Upload]:
    stmt = select(Upload).where(Upload.trial_id == trial_id).order_by(Upload.camera)
    return list(db.scalars(stmt))
