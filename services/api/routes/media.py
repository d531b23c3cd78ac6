"""A trial's videos, streamed for the browser's <video> (Range requests answer 206), and a
run's 2D keypoints per camera as JSON, for the overlay drawn over them.

A <video> element cannot send the bearer token, so `GET /trials/{id}/videos` (which needs
it) hands out URLs signed with the server's key (services.settings: MARKERFLOW_SECRET_KEY or a
random key kept in the data folder, never a default). A link is bound to the token that asked
for it: it opens nothing once that token is revoked or its owner loses the trial, and it
expires within minutes. The stream accepts a signed link or the bearer token itself.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import re
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Annotated

import numpy as np
from fastapi import APIRouter, Depends, Path, Query, Request, status
from fastapi.responses import FileResponse
from fastapi.security import APIKeyQuery, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from pipeline.errors import KeypointFileError
from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import read_keypoints_npz
from pipeline.report import ReportError, read_report
from services.api.calibration_check import camera_names
from services.api.deps import (
    DbSessionDep,
    OwnedRun,
    OwnedTrial,
    PathId,
    SettingsDep,
    StoreDep,
    get_db,
)
from services.api.errors import ApiError, not_found
from services.api.playable_video import PlayableFile, TranscodeError, playable_file
from services.api.schemas.common import Page
from services.api.schemas.media import CameraKeypoints2D, RunKeypoints2D, TrialVideo
from services.db import accounts, artifacts, capture
from services.db.enums import ArtifactKind, UploadKind
from services.db.tables import Artifact, Trial, Upload
from services.settings import Settings
from services.storage import ArtifactStore

router = APIRouter(tags=["media"])
log = logging.getLogger(__name__)

#: How long a signed video URL stays valid; the dashboard fetches new ones when a link lapses.
VIDEO_URL_TTL_S = 15 * 60
CameraPath = Annotated[str, Path(min_length=1, max_length=64)]
#: A signature is HMAC-SHA256 in lowercase hex; anything else is refused before any compare.
SIGNATURE = re.compile("[0-9a-f]{64}")
_CAMERA_DIR = re.compile(r"/cam(\d+)/[^/]+$")
_bearer = HTTPBearer(auto_error=False)
# The signed link is the other way in, so the spec lists it as an alternative to the bearer
# token (a <video> sends neither header nor token).
_signed = APIKeyQuery(
    name="signature",
    auto_error=False,
    description="the signature of a link from GET /trials/{trial_id}/videos (lowercase hex)",
)


def _signature(settings: Settings, trial_id: int, camera: str, viewer: int, expires: int) -> str:
    message = f"video:{trial_id}:{camera}:{viewer}:{expires}".encode()
    return hmac.new(settings.signing_key(), message, hashlib.sha256).hexdigest()


def _videos(db: Session, trial: Trial) -> list[Upload]:
    return [u for u in capture.list_uploads(db, trial_id=trial.id) if u.kind == UploadKind.VIDEO]


@router.get("/trials/{trial_id}/videos", response_model=Page[TrialVideo])
def list_trial_videos(
    request: Request, trial: OwnedTrial, db: DbSessionDep, settings: SettingsDep
) -> Page[TrialVideo]:
    """The trial's uploaded videos, one per camera in calibration order, each with a signed
    URL a <video> element can stream."""
    expires = int(time.time()) + VIDEO_URL_TTL_S
    order = {name: i for i, name in enumerate(camera_names(trial.session.calibration))}
    data = []
    for upload in sorted(_videos(db, trial), key=lambda u: order.get(u.camera, len(order))):
        path = request.app.url_path_for(
            "stream_trial_video", trial_id=str(trial.id), camera=upload.camera
        )
        viewer = request.state.token_id
        signature = _signature(settings, trial.id, upload.camera, viewer, expires)
        data.append(
            TrialVideo(
                camera=upload.camera,
                upload_id=upload.id,
                filename=upload.filename,
                width=upload.width,
                height=upload.height,
                fps=upload.fps,
                frame_count=upload.frame_count,
                url=f"{path}?viewer={viewer}&expires={expires}&signature={signature}",
                url_expires_at=datetime.fromtimestamp(expires, UTC),
            )
        )
    return Page(data=data, count=len(data))


@dataclass(frozen=True)
class _VideoTarget:
    key: str
    filename: str


# The stream may last as long as the viewer watches: its database session closes as soon as
# the route has found the file (scope="function"), not when the last byte is sent.
ShortSessionDep = Annotated[Session, Depends(get_db, scope="function")]


def _signed_trial(
    db: Session, settings: Settings, trial_id: int, camera: str, link: tuple[int, int, str]
) -> Trial | None:
    """The trial a signed link opens: its signature must match, it must not have expired (nor
    claim to last longer than a link is issued for), and the token it was issued to must still
    be live and own the trial."""
    viewer, expires, signature = link
    now = time.time()
    expected = _signature(settings, trial_id, camera, viewer, expires)
    well_formed = SIGNATURE.fullmatch(signature) is not None  # ASCII hex: comparable bytes
    valid = well_formed and hmac.compare_digest(signature.encode(), expected.encode())
    owner = accounts.live_token_owner(db, viewer) if valid else None
    if not valid or not now <= expires <= now + VIDEO_URL_TTL_S + 60 or owner is None:
        raise ApiError(
            status.HTTP_403_FORBIDDEN,
            "signature",
            "this video link has expired or is invalid; reload the page for a new one",
        )
    return capture.get_owned_trial(db, owner_id=owner, trial_id=trial_id)


def _video_target(
    trial_id: PathId,
    camera: CameraPath,
    db: ShortSessionDep,
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    viewer: Annotated[
        int | None, Query(ge=1, le=2**62, description="from a signed URL: the token it is for")
    ] = None,
    expires: Annotated[int | None, Query(ge=0, le=2**62, description="from a signed URL")] = None,
    signature: Annotated[str | None, Depends(_signed)] = None,
) -> _VideoTarget:
    if signature is not None:
        link = (viewer or 0, expires or 0, signature)
        trial = _signed_trial(db, settings, trial_id, camera, link)
    else:
        user = accounts.authenticate_token(db, credentials.credentials) if credentials else None
        if user is None:
            raise ApiError(
                status.HTTP_401_UNAUTHORIZED,
                "authorization",
                "send `Authorization: Bearer <token>`, or use a signed URL from "
                "GET /trials/{trial_id}/videos",
                headers={"WWW-Authenticate": "Bearer"},
            )
        db.commit()  # keep the token's last_used_at when it was touched
        trial = capture.get_owned_trial(db, owner_id=user.id, trial_id=trial_id)
    if trial is None:
        raise not_found("trial", trial_id)
    upload = next((u for u in _videos(db, trial) if u.camera == camera), None)
    if upload is None:
        raise ApiError(
            status.HTTP_404_NOT_FOUND, "camera", f"trial {trial_id} has no video for {camera!r}"
        )
    return _VideoTarget(upload.storage_key, upload.filename)


@router.get(
    "/trials/{trial_id}/videos/{camera}",
    name="stream_trial_video",
    response_class=FileResponse,
    responses={
        200: {"content": {"video/mp4": {}, "video/webm": {}}},
        206: {"description": "the byte range the `Range` header asked for"},
        401: {"description": "neither a bearer token nor a `signature` was sent"},
        403: {
            "description": "a `signature` was sent that is wrong, has expired, or was issued "
            "to a token that has since been revoked"
        },
        416: {"description": "the range lies outside the file"},
    },
)
def stream_trial_video(
    target: Annotated[_VideoTarget, Depends(_video_target)], store: StoreDep
) -> FileResponse:
    """One camera's uploaded video, as a browser plays it: the file itself when it is H.264,
    VP8, VP9 or AV1, otherwise (e.g. OpenCV's `mp4v`, HEVC) an H.264 copy with the same
    frames, made on first request. Honours `Range` (206), so a <video> can seek."""
    file = _playable(store, target)
    stem = target.filename.rsplit(".", 1)[0]
    name = f"{stem}{file.path.suffix}" if file.transcoded else target.filename
    return FileResponse(
        file.path, media_type=file.media_type, filename=name, content_disposition_type="inline"
    )


def _playable(store: ArtifactStore, target: _VideoTarget) -> PlayableFile:
    if not store.exists(target.key):
        raise ApiError(status.HTTP_404_NOT_FOUND, "camera", "the video's file is missing")
    try:
        return playable_file(store, target.key, target.filename)
    except TranscodeError as exc:
        raise ApiError(status.HTTP_422_UNPROCESSABLE_CONTENT, "camera", str(exc)) from None


# --- 2D keypoints -------------------------------------------------------------------------


def _rows(keypoints: np.ndarray) -> list[list[list[float | None]]]:
    """(T, K, 3) -> nested lists, NaN -> None, rounded (0.01 px, 0.001 confidence)."""
    conf = np.nan_to_num(keypoints[..., 2:], nan=0.0)
    out = np.concatenate([np.round(keypoints[..., :2], 2), np.round(conf, 3)], axis=-1)
    out = out.astype(object)
    missing = ~np.isfinite(keypoints[..., :2]).all(axis=-1)
    out[missing] = [None, None, 0.0]
    return out.tolist()


def _first_frames(store: ArtifactStore, report: Artifact | None) -> dict[str, int]:
    """triangulation's `first_frame` per camera from the run's report, if written."""
    if report is None or not store.exists(report.storage_key):
        return {}
    try:
        tri = read_report(store.path_for(report.storage_key)).steps.triangulation
    except ReportError as exc:
        # the keypoints do not depend on the report: served, without the sync trim
        log.warning("run %s: no sync trim for its 2D keypoints: %s", report.run_id, exc)
        return {}
    return dict(tri.first_frame) if tri else {}


@router.get("/runs/{run_id}/keypoints-2d", response_model=RunKeypoints2D)
def read_run_keypoints_2d(
    run: OwnedRun,
    db: DbSessionDep,
    store: StoreDep,
    camera: Annotated[str | None, Query(max_length=64, description="one camera only")] = None,
) -> RunKeypoints2D:
    """The run's 2D keypoints per camera (the pose step's `keypoints_2d` artifacts, in
    markerflow's 20-keypoint order), with each camera's frame rate and the sync trim that
    puts frame 0 of the 3D keypoints at `first_frame` of the camera's video. Cameras whose
    pose step has not finished are left out."""
    trial = db.get_one(Trial, run.trial_id)
    names = camera_names(trial.session.calibration)
    listed = artifacts.list_artifacts(db, run_id=run.id)
    report = next((a for a in listed if a.kind == ArtifactKind.REPORT_JSON), None)
    first = _first_frames(store, report)
    cameras = []
    for artifact in listed:
        match = _CAMERA_DIR.search(artifact.storage_key)
        if artifact.kind != ArtifactKind.KEYPOINTS_2D or match is None:
            continue
        index = int(match.group(1))
        name = names[index] if index < len(names) else f"cam{index}"
        if camera is not None and name != camera:
            continue
        try:
            pose = read_keypoints_npz(store.path_for(artifact.storage_key))
        except (KeypointFileError, FileNotFoundError):
            continue  # not written yet or gone: the camera is left out, as documented
        kp = pose.to_markerflow()
        cameras.append(
            CameraKeypoints2D(
                camera=name,
                fps=pose.fps,
                frames=int(kp.shape[0]),
                first_frame=first.get(name),
                keypoints=_rows(kp),
            )
        )
    if camera is not None and not cameras:
        raise ApiError(
            status.HTTP_404_NOT_FOUND, "camera", f"run {run.id} has no 2D keypoints for {camera!r}"
        )
    order = {n: i for i, n in enumerate(names)}
    cameras.sort(key=lambda c: order.get(c.camera, len(order)))
    return RunKeypoints2D(
        run_id=run.id, trial_id=trial.id, keypoint_names=list(KEYPOINTS), cameras=cameras
    )
