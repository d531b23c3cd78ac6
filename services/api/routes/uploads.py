"""Per-camera inputs of a trial: a video (probed with OpenCV) or a 2D keypoints file."""

from __future__ import annotations

import logging
import uuid
from dataclasses import dataclass, replace
from pathlib import PurePosixPath
from typing import Annotated

from fastapi import APIRouter, Path, Request, Response, status
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import ClientDisconnect

from services.api.calibration_check import camera_names
from services.api.deps import DbSessionDep, OwnedTrial, SettingsDep, StoreDep, db_call, db_lease
from services.api.errors import ApiError
from services.api.keypoint_probe import KeypointProbe, KeypointProbeError, probe_keypoints
from services.api.multipart import (
    FILE_FIELD,
    FRAMING_BYTES,
    MultipartError,
    receive_file,
    sync_body,
)
from services.api.playable_video import copy_keys
from services.api.probe import VideoProbe, VideoProbeError, probe_video
from services.api.processing import BUSY
from services.api.schemas.common import Page
from services.api.schemas.uploads import UploadPublic
from services.db import capture
from services.db.enums import TrialStatus, UploadKind
from services.db.tables import Trial, Upload
from services.storage import ArtifactStore, UploadTooLargeError, upload_key

log = logging.getLogger(__name__)
router = APIRouter(tags=["uploads"])

KIND_BY_EXTENSION: dict[str, UploadKind] = {
    ".mp4": UploadKind.VIDEO,
    ".mov": UploadKind.VIDEO,
    ".avi": UploadKind.VIDEO,
    ".json": UploadKind.KEYPOINTS,
    ".npz": UploadKind.KEYPOINTS,
    ".zip": UploadKind.KEYPOINTS,
}
MAX_FILENAME = 255

_FORM_SCHEMA = {
    "required": True,
    "content": {
        "multipart/form-data": {
            "schema": {
                "type": "object",
                "required": [FILE_FIELD],
                "properties": {
                    "kind": {
                        "type": "string",
                        "enum": [k.value for k in UploadKind],
                        "description": "inferred from the file extension when left out; "
                        "send it before `file`",
                    },
                    FILE_FIELD: {"type": "string", "format": "binary"},
                },
            }
        }
    },
}


def _unprocessable(field: str, message: str) -> ApiError:
    return ApiError(status.HTTP_422_UNPROCESSABLE_CONTENT, field, message)


def display_filename(raw: str) -> str:
    """The client's filename reduced to a display name (metadata only: keys never use it)."""
    name = PurePosixPath(raw.replace("\\", "/")).name
    name = "".join(ch for ch in name if ch.isprintable()).strip()
    if name in ("", ".", ".."):
        return "upload"
    return name[:MAX_FILENAME]


def upload_kind(fields: dict[str, str], filename: str) -> UploadKind | None:
    """The `kind` form field, else the kind the extension implies, else None."""
    text = fields.get("kind")
    if text is not None:
        try:
            return UploadKind(text.strip().lower())
        except ValueError:
            kinds = [k.value for k in UploadKind]
            raise _unprocessable("kind", f"must be one of {kinds}, got {text!r}") from None
    return KIND_BY_EXTENSION.get(PurePosixPath(filename.lower()).suffix)


def _check_target(trial: Trial, camera: str) -> None:
    if trial.status in BUSY:
        raise ApiError(
            status.HTTP_409_CONFLICT,
            "status",
            f"trial {trial.id} is {trial.status.value}; wait for its run before replacing inputs",
        )
    cameras = camera_names(trial.session.calibration)
    if not cameras:
        raise _unprocessable("camera", f"session {trial.session_id} has no calibration yet")
    if camera not in cameras:
        raise _unprocessable("camera", f"unknown camera {camera!r}; valid cameras: {cameras}")


@dataclass(frozen=True)
class _Stored:
    key: str
    kind: UploadKind
    filename: str
    size: int
    sha256: str


def _store_upload(
    request: Request, trial: Trial, settings_max: int, store: ArtifactStore
) -> _Stored:
    """Stream the body to the store; the object is removed again if anything fails."""
    uid = uuid.uuid4()
    chosen: dict[str, UploadKind] = {}

    def choose_key(fields: dict[str, str], filename: str) -> str:
        # A `kind` field sent after the file is honoured below by moving the object, and a
        # keypoint file is renamed to what its content is once it is read (`_accept`).
        chosen["kind"] = upload_kind(fields, filename) or UploadKind.VIDEO
        return upload_key(trial.session_id, trial.id, uid, chosen["kind"])

    received = receive_file(
        sync_body(request),
        request.headers.get("content-type"),
        store=store,
        choose_key=choose_key,
        max_bytes=settings_max,
    )
    key = received.stored.key
    try:
        kind = upload_kind(received.fields, received.filename)
        if kind is None:
            exts = sorted(KIND_BY_EXTENSION)
            raise _unprocessable("kind", f"send `kind`, or a filename ending in one of {exts}")
        if received.stored.size == 0:
            raise _unprocessable(FILE_FIELD, "the file is empty")
        if kind != chosen["kind"]:
            moved = upload_key(trial.session_id, trial.id, uid, kind)
            store.put_file(moved, store.path_for(key))
            store.delete(key)
            key = moved
    except BaseException:
        store.delete(key)
        raise
    filename = display_filename(received.filename)
    return _Stored(key, kind, filename, received.stored.size, received.stored.sha256)


def _before_body(db: Session, trial: Trial, camera: str) -> None:
    _check_target(trial, camera)
    db.commit()  # end the read transaction: the upload may take minutes


def _record(
    db: Session,
    trial: Trial,
    camera: str,
    stored: _Stored,
    probe: VideoProbe | KeypointProbe | None,
) -> tuple[Upload, str | None, bool]:
    """Add the row, and mark the trial uploaded once every camera has its input."""
    db.expire_all()  # the trial and its calibration may have changed during the upload
    # Locked so concurrent uploads of its cameras agree on when it is complete.
    trial = db.get_one(Trial, trial.id, with_for_update=True)
    _check_target(trial, camera)
    existed = any(u.camera == camera for u in capture.list_uploads(db, trial_id=trial.id))
    upload, replaced_key = capture.add_upload(
        db,
        trial,
        camera=camera,
        kind=stored.kind,
        filename=stored.filename,
        storage_key=stored.key,
        size_bytes=stored.size,
        sha256=stored.sha256,
        fps=probe.fps if probe else None,
        frame_count=probe.frame_count if probe else None,
        width=probe.width if probe else None,
        height=probe.height if probe else None,
    )
    uploaded = {u.camera for u in capture.list_uploads(db, trial_id=trial.id)}
    if trial.status == TrialStatus.CREATED and set(camera_names(trial.session.calibration)) <= (
        uploaded
    ):
        capture.set_trial_status(db, trial, TrialStatus.UPLOADED)
    db.commit()
    return upload, replaced_key, existed


def _accept_keypoints(
    store: ArtifactStore, trial: Trial, stored: _Stored
) -> tuple[KeypointProbe, _Stored]:
    """Read the keypoints as the worker will; keep them as what they are (.npz or .zip)."""
    try:
        probe = probe_keypoints(store.path_for(stored.key))
    except KeypointProbeError as exc:
        code = (
            status.HTTP_413_CONTENT_TOO_LARGE
            if exc.too_large
            else status.HTTP_422_UNPROCESSABLE_CONTENT
        )
        raise ApiError(code, FILE_FIELD, f"{stored.filename}: {exc.message}") from None
    if not stored.key.endswith(f".{probe.format}"):
        uid = uuid.UUID(PurePosixPath(stored.key).stem)
        moved = upload_key(trial.session_id, trial.id, uid, UploadKind.KEYPOINTS, probe.format)
        store.put_file(moved, store.path_for(stored.key))
        store.delete(stored.key)
        stored = replace(stored, key=moved)
    return probe, stored


def _accept(
    db: Session, store: ArtifactStore, trial: Trial, camera: str, stored: _Stored
) -> tuple[Upload, bool]:
    """Probe a video, record the upload, drop the file it replaces. On any failure the new
    object is deleted, so nothing is left half-written. Runs whole in one worker thread, so
    a cancelled request still cleans up."""
    try:
        probe: VideoProbe | KeypointProbe | None = None
        if stored.kind == UploadKind.VIDEO:
            try:
                probe = probe_video(store.path_for(stored.key))
            except VideoProbeError as exc:
                raise _unprocessable(FILE_FIELD, f"{stored.filename}: {exc.message}") from None
        else:
            probe, stored = _accept_keypoints(store, trial, stored)
        upload, replaced_key, existed = _record(db, trial, camera, stored, probe)
    except BaseException:
        db.rollback()
        store.delete(stored.key)
        raise
    if replaced_key is not None:
        store.delete(replaced_key)
        for key in copy_keys(replaced_key):  # its browser copy, if one was made
            store.delete(key)
    return upload, existed


@router.put(
    "/trials/{trial_id}/uploads/{camera}",
    response_model=UploadPublic,
    status_code=status.HTTP_201_CREATED,
    openapi_extra={"requestBody": _FORM_SCHEMA},
    responses={200: {"description": "replaced this camera's earlier upload"}},
)
async def put_upload(
    request: Request,
    response: Response,
    trial: OwnedTrial,
    camera: Annotated[str, Path(min_length=1, max_length=64)],
    db: DbSessionDep,
    store: StoreDep,
    settings: SettingsDep,
) -> Upload:
    """Upload one camera's video (.mp4/.mov/.avi) or 2D keypoints as the multipart field
    `file`. Videos must open in OpenCV and decode; their fps, frame count and size are stored.
    Keypoints are an NPZ (`keypoints`, `layout`, optional `fps`) or a zip of one camera's
    OpenPose JSON folder; they are read whole before they are accepted, and kept as what they
    are. When every calibration camera has an upload the trial is `uploaded`.
    """
    max_bytes = settings.max_upload_bytes
    await run_in_threadpool(_before_body, db, trial, camera)
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > max_bytes + FRAMING_BYTES:
        raise UploadTooLargeError("request body", max_bytes)

    try:
        # The body may take minutes and needs no database: let other requests have the slot.
        async with db_lease(request).paused():
            stored = await run_in_threadpool(_store_upload, request, trial, max_bytes, store)
    except MultipartError as exc:
        status_code = (
            status.HTTP_415_UNSUPPORTED_MEDIA_TYPE
            if exc.field == "content-type"
            else status.HTTP_422_UNPROCESSABLE_CONTENT
        )
        raise ApiError(status_code, exc.field, exc.message) from None
    except ClientDisconnect:
        raise ApiError(status.HTTP_400_BAD_REQUEST, FILE_FIELD, "client disconnected") from None

    upload, existed = await run_in_threadpool(_accept, db, store, trial, camera, stored)
    if existed:
        response.status_code = status.HTTP_200_OK
    return upload


@router.get("/trials/{trial_id}/uploads", response_model=Page[UploadPublic])
async def list_uploads(request: Request, trial: OwnedTrial, db: DbSessionDep) -> Page[UploadPublic]:
    rows = await db_call(request, capture.list_uploads, db, trial_id=trial.id)
    data = [UploadPublic.model_validate(u) for u in rows]
    return Page(data=data, count=len(data))
