"""From a run id to what the pipeline's step functions take: a `pipeline.session.Session`, the
trial's `TrialSpec`, the output directory and the `RunConfig`.

Everything is re-read from the database and the store on every call, so a task works from the
world as it is, not from what was true when it was queued. The output directory is the store's
path of the run's prefix; the pipeline writes its files there under fixed names (in a folder
named after the trial's id, never its user-given name), and the tasks copy each result to its
`artifact_key` beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session as DbSession

from pipeline.camera import cameras_from_dict
from pipeline.config import RunConfig, select_cameras
from pipeline.errors import PipelineError
from pipeline.session import Session, SubjectInfo, TrialSpec
from services.db.enums import TrialKind, UploadKind
from services.db.errors import NotFoundError
from services.db.tables import CaptureSession, Run, Subject, Trial, Upload
from services.settings import get_settings
from services.storage import ArtifactStore, run_prefix, trial_prefix

# A camera name becomes a file name (pose/<camera>.npz): it must not leave its folder.
_UNSAFE_IN_FILE_NAMES = ("/", "\\", "\x00")


@dataclass(frozen=True)
class RunContext:
    run_id: int
    trial_id: int
    session_id: int
    trial_name: str
    kind: TrialKind
    session: Session
    trial: TrialSpec
    out: Path
    config: RunConfig
    #: the cameras this run uses, in calibration order
    cameras: tuple[str, ...]
    #: camera name -> its index in the calibration (the `cam{i}` of artifact keys)
    camera_index: dict[str, int]
    #: the markers a session with no static trial scales on (services.worker.session_scaling)
    scaling_trials: tuple[tuple[str, Path], ...] | None = None


def work_trial_name(trial_id: int) -> str:
    return f"trial-{trial_id}"


def run_config(settings: dict[str, Any], ik_workers: int | None = None) -> RunConfig:
    """The run's stored config, read back with the pipeline's one validator, and this worker's
    `ik_workers` (a resource, not stored)."""
    config = RunConfig.from_dict(settings)
    return config if ik_workers is None else replace(config, ik_workers=ik_workers)


def _source_kind(trial: Trial, uploads: list[Upload]) -> str:
    kinds = {u.kind for u in uploads}
    if len(kinds) > 1:
        raise PipelineError(
            f"trial {trial.name!r} mixes video and keypoint uploads; upload one kind for every "
            "camera"
        )
    return "videos" if kinds == {UploadKind.VIDEO} else "keypoints"


# Built once: building a statement and its cache key cost about as much as running it.
_TRIAL_ROWS = (
    select(Trial, CaptureSession, Subject)
    .join(CaptureSession, CaptureSession.id == Trial.session_id)
    .join(Subject, Subject.id == CaptureSession.subject_id)
    .where(Trial.id == bindparam("trial_id"))
)
_UPLOADS = select(Upload).where(Upload.trial_id == bindparam("trial_id"))


def load_run_context(db: DbSession, store: ArtifactStore, run_id: int) -> RunContext:
    """Raises NotFoundError if the run is gone, PipelineError if its inputs cannot be run."""
    run = db.get(Run, run_id)
    if run is None:
        raise NotFoundError("run", run_id)
    # One query for the three rows every task needs (each task reads them anew).
    trial, capture, subject = db.execute(_TRIAL_ROWS, {"trial_id": run.trial_id}).one()
    if not capture.calibration:
        raise PipelineError(
            f"session {capture.id} has no calibration; upload one before processing"
        )
    cameras = tuple(cameras_from_dict(capture.calibration, f"session {capture.id} calibration"))
    for cam in cameras:
        if any(ch in cam.name for ch in _UNSAFE_IN_FILE_NAMES):
            raise PipelineError(
                f"camera {cam.name!r}: a camera name cannot contain '/', '\\' or NUL; rename it "
                "in the calibration"
            )
    index = {cam.name: i for i, cam in enumerate(cameras)}
    config = run_config(run.settings, get_settings().ik_workers)
    selected = select_cameras(list(index), config.selection.cameras)
    uploads = list(db.scalars(_UPLOADS, {"trial_id": trial.id}))
    by_camera = {u.camera: u for u in uploads if u.camera in selected}
    missing = [c for c in selected if c not in by_camera]
    if missing:
        raise PipelineError(
            f"trial {trial.name!r} has no upload for camera(s) {', '.join(missing)}; upload "
            "them or leave those cameras out of the run"
        )
    spec = TrialSpec(
        name=work_trial_name(trial.id),
        kind=trial.kind.value,
        sources={c: store.path_for(by_camera[c].storage_key) for c in selected},
        source_kind=_source_kind(trial, list(by_camera.values())),
    )
    session = Session(
        root=store.path_for(trial_prefix(capture.id, trial.id)),
        subject=SubjectInfo(
            subject.height_m, subject.mass_kg, subject.sex.value if subject.sex else None
        ),
        cameras=cameras,
        trials=(spec,),
    )
    return RunContext(
        run_id=run.id,
        trial_id=trial.id,
        session_id=capture.id,
        trial_name=trial.name,
        kind=trial.kind,
        session=session,
        trial=spec,
        out=store.path_for(run_prefix(capture.id, trial.id, run.id)),
        config=config,
        cameras=selected,
        camera_index=index,
    )
