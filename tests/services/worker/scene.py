"""Synthetic capture sessions put straight into the data layer and the artifact store.

Two cameras see `pipeline.synthetic.trials` keypoints, as `pipeline.synthetic.views` projects them
(body-25 layout, with a right-arm raise at the start to synchronize on).
"""

from __future__ import annotations

import hashlib
import uuid
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from pipeline.camera import Camera, cameras_to_dict
from pipeline.config import CameraSelection, RunConfig
from pipeline.run.steps import configured_steps
from pipeline.stage_configs import AUTO_ENHANCER
from pipeline.synthetic.trials import SyntheticTrial, synthesize_trial
from pipeline.synthetic.views import fixed_pair, write_keypoint_upload
from services.db import accounts, capture, runs, subjects
from services.db.engine import session_scope
from services.db.enums import StepName, TrialKind, TrialStatus, UploadKind
from services.db.tables import Trial
from services.storage import LocalArtifactStore, upload_key

SEED = 3
RATE_HZ = 60.0
SETTINGS = RunConfig(selection=CameraSelection(("cam0", "cam1"))).to_dict()


cameras = fixed_pair


@cache
def trial(motion: str, duration_s: float | None = None) -> SyntheticTrial:
    return synthesize_trial(motion, SEED, rate_hz=RATE_HZ, duration_s=duration_s)


def keypoint_npz(motion: str, duration_s: float | None, camera: Camera, path: Path) -> Path:
    """One camera's 2D keypoints of the motion, as an upload would carry them."""
    kp = trial(motion, duration_s).keypoints_clean
    return write_keypoint_upload(kp, camera, path, f"synthetic {motion}")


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
    known_height: bool = True,
    settings: dict | None = None,
) -> SessionIds:
    """A user, subject, calibrated session, its trials with keypoint uploads, and a queued run
    for each trial named in `queue` (default: all), as the API would leave them. Without
    `known_height` the subject has no height (the pipeline estimates it); `settings`: the
    runs' (default SETTINGS)."""
    cams = cameras()
    subject_info = trial("static").subject
    queue = tuple(trials) if queue is None else queue
    with session_scope(url) as db:
        user = accounts.create_user(db, email=f"{uuid.uuid4().hex[:12]}@example.org")
        subject = subjects.create_subject(
            db,
            owner_id=user.id,
            name="synthetic",
            height_m=subject_info.height_m if known_height else None,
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
                run_id = queue_run(db, row, settings or SETTINGS).id
            ids[name] = TrialIds(row.id, run_id)
        return SessionIds(user.id, sess.id, ids)


def queue_run(db, trial: Trial, settings: dict | None = None):
    run = runs.create_run(
        db,
        trial,
        pipeline_version="test",
        model_versions={"enhancer": {"name": AUTO_ENHANCER, "version": None}},
        settings=settings or SETTINGS,
        steps=[StepName(n) for n in configured_steps(RunConfig.from_dict(settings or SETTINGS))],
    )
    capture.set_trial_status(db, trial, TrialStatus.QUEUED)
    return run


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


ALL_STEPS = tuple(StepName)
