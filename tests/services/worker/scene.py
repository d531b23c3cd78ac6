"""Synthetic capture sessions put straight into the data layer and the artifact store.

Two cameras see `pipeline.synthetic` keypoints (projected, in the body-25 layout); each trial
starts with a quick right-arm raise so the cameras can be synchronized (a still or periodic
motion alone cannot), as a real recording would.
"""

from __future__ import annotations

import hashlib
import uuid
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from pipeline.camera import Camera, cameras_to_dict
from pipeline.enhancer import DEFAULT_ENHANCER
from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import BODY_25
from pipeline.pose.result import PoseResult
from pipeline.synthetic import SyntheticTrial, synthesize_trial
from services.db import accounts, capture, runs, subjects
from services.db.enums import StepName, TrialKind, TrialStatus, UploadKind
from services.db.models import Trial
from services.db.session import session_scope
from services.storage import LocalArtifactStore, upload_key

SEED = 3
RATE_HZ = 60.0
SETTINGS = {"enhancer": DEFAULT_ENHANCER, "filter_cutoff_hz": 12.0, "cameras": ["cam0", "cam1"]}


def _look_at(centre: np.ndarray, target: np.ndarray) -> np.ndarray:
    z = target - centre
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def cameras() -> list[Camera]:
    out = []
    for name, azimuth_deg in (("cam0", 45.0), ("cam1", -45.0)):
        a = np.deg2rad(azimuth_deg)
        centre = np.array([4.0 * np.cos(a), 1.2, 4.0 * np.sin(a)])
        R = _look_at(centre, np.array([0.0, 0.8, 0.0]))
        K = np.array([[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]])
        out.append(Camera(name, K, np.zeros(5), (1280, 720), R, -R @ centre))
    return out


@cache
def trial(motion: str, duration_s: float | None = None) -> SyntheticTrial:
    return synthesize_trial(motion, SEED, rate_hz=RATE_HZ, duration_s=duration_s)


def keypoint_npz(motion: str, duration_s: float | None, camera: Camera, path: Path) -> Path:
    """One camera's 2D keypoints of the motion, as an upload would carry them."""
    kp = trial(motion, duration_s).keypoints_clean
    pos = kp.positions.copy()
    t = np.arange(kp.n_frames) / RATE_HZ
    raise_m = 0.35 * np.exp(-(((t - 0.3) / 0.08) ** 2))  # the sync gesture
    pos[:, KEYPOINTS.index("RWrist"), 1] += raise_m
    pos[:, KEYPOINTS.index("RElbow"), 1] += 0.5 * raise_m
    uv = camera.project(pos.reshape(-1, 3)).reshape(kp.n_frames, len(KEYPOINTS), 2)
    body25 = np.full((kp.n_frames, BODY_25.n_keypoints, 3), np.nan)
    body25[..., 2] = 0.0
    for j, name in enumerate(KEYPOINTS):
        if name in BODY_25.names:
            i = BODY_25.names.index(name)
            body25[:, i, :2] = uv[:, j]
            body25[:, i, 2] = 0.9
    write_keypoints_npz(path, PoseResult(body25, BODY_25, f"synthetic {motion}", RATE_HZ))
    return path


@dataclass(frozen=True)
class TrialIds:
    trial_id: int
    run_id: int


@dataclass(frozen=True)
class SessionIds:
    user_id: int
    session_id: int
    trials: dict[str, TrialIds]


def make_session(
    url: str,
    store: LocalArtifactStore,
    tmp: Path,
    trials: dict[str, tuple[TrialKind, str, float | None]],
    *,
    queue: tuple[str, ...] | None = None,
) -> SessionIds:
    """A user, subject, calibrated session, its trials with keypoint uploads, and a queued run
    for each trial named in `queue` (default: all), as the API would leave them."""
    cams = cameras()
    subject_info = trial("static").subject
    queue = tuple(trials) if queue is None else queue
    with session_scope(url) as db:
        user = accounts.create_user(db, email=f"{uuid.uuid4().hex[:12]}@example.org")
        subject = subjects.create_subject(
            db,
            owner_id=user.id,
            name="synthetic",
            height_m=subject_info.height_m,
            mass_kg=subject_info.mass_kg,
        )
        sess = capture.create_session(
            db, owner_id=user.id, subject_id=subject.id, calibration=cameras_to_dict(cams)
        )
        ids: dict[str, TrialIds] = {}
        for name, (kind, motion, duration_s) in trials.items():
            row = capture.create_trial(db, sess, name=name, kind=kind)
            for cam in cams:
                src = keypoint_npz(motion, duration_s, cam, tmp / f"{row.id}_{cam.name}.npz")
                key = upload_key(sess.id, row.id, uuid.uuid4(), UploadKind.KEYPOINTS)
                stored = store.put_file(key, src)
                capture.add_upload(
                    db,
                    row,
                    camera=cam.name,
                    kind=UploadKind.KEYPOINTS,
                    filename=src.name,
                    storage_key=key,
                    size_bytes=stored.size,
                    sha256=stored.sha256,
                )
            capture.set_trial_status(db, row, TrialStatus.UPLOADED)
            run_id = 0
            if name in queue:
                run_id = queue_run(db, row).id
            ids[name] = TrialIds(row.id, run_id)
        return SessionIds(user.id, sess.id, ids)


def queue_run(db, trial: Trial):
    run = runs.create_run(
        db,
        trial,
        pipeline_version="test",
        model_versions={"enhancer": {"name": SETTINGS["enhancer"]}},
        settings=SETTINGS,
    )
    capture.set_trial_status(db, trial, TrialStatus.QUEUED)
    return run


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


ALL_STEPS = tuple(StepName)
