"""Turning a request to process trials into queued Runs, and handing them to the queue.

Run settings are the overrides resolved against the pipeline's defaults, so every Run
stores the whole config it was made with: `pipeline.config.RunConfig.to_dict()`, which the
worker reads back with `RunConfig.from_dict`.
"""

from __future__ import annotations

import importlib.metadata
import logging
from collections.abc import Sequence
from dataclasses import replace
from functools import lru_cache
from typing import Any

from fastapi import status
from sqlalchemy.orm import Session

from models.registry import load_registry
from pipeline.config import CameraSelection, RunConfig, select_cameras
from pipeline.enhancement.choice import resolve_enhancer
from pipeline.errors import ConfigError, PipelineError, PoseModelError
from pipeline.pose.cards import get_pose_model, list_pose_models
from pipeline.pose.source_layout import expected_layout
from pipeline.run.steps import configured_steps
from pipeline.stage_configs import AUTO_ENHANCER, DEFAULT_ENHANCER
from services.api.calibration_check import camera_names
from services.api.errors import ApiError
from services.api.schemas.runs import RunOverrides
from services.db import capture, runs
from services.db.enums import RunStatus, StepName, TrialStatus, UploadKind
from services.db.tables import Run, Trial
from services.queue_contract import Dispatcher, DispatchError
from services.settings import get_settings
from services.storage import ArtifactStore

log = logging.getLogger(__name__)

BUSY = frozenset({TrialStatus.QUEUED, TrialStatus.PROCESSING})
READY = frozenset({TrialStatus.UPLOADED, TrialStatus.DONE, TrialStatus.FAILED})


@lru_cache(maxsize=1)
def pipeline_version() -> str:
    try:
        return importlib.metadata.version("markerflow")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def check_enhancer(name: str, field: str = "enhancer") -> str | None:
    """The version of the registered enhancer `name` (None for 'auto', which the worker
    resolves from the trial's 2D layout and records when it runs); 422 listing the known ones
    if none."""
    if name == AUTO_ENHANCER:
        return None
    for entry in load_registry().of_kind("enhancer"):
        if entry.name == name:
            return entry.version
    known = sorted(e.name for e in load_registry().of_kind("enhancer"))
    raise ApiError(
        status.HTTP_422_UNPROCESSABLE_CONTENT,
        field,
        f"unknown enhancer {name!r}; use {AUTO_ENHANCER!r} or one of {known}",
    )


def resolve_settings(
    overrides: RunOverrides, calibration_cameras: Sequence[str], *, field_prefix: str = ""
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(settings, model_versions) for one trial, or 422 naming the bad override. The settings
    are the whole resolved config (`RunConfig.to_dict()`): the overrides merged onto the
    defaults, validated once by the pipeline, with the cameras this run uses."""
    doc = RunConfig().to_dict()
    doc["pose"]["model"] = get_settings().default_pose
    try:
        config = RunConfig.from_dict(_merged(doc, overrides.model_dump(exclude_unset=True)))
        version = check_enhancer(config.enhancer.model, f"{field_prefix}enhancer.model")
        if not calibration_cameras:
            raise ApiError(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                "calibration",
                "the session has no calibration",
            )
        cameras = select_cameras(calibration_cameras, config.selection.cameras)
    except ConfigError as exc:
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT, f"{field_prefix}{exc.path}", exc.message
        ) from None
    check_pose(config.pose.model, f"{field_prefix}pose.model")
    config = replace(config, selection=CameraSelection(cameras))
    name = config.enhancer.model
    return config.to_dict(), {"enhancer": {"name": name, "version": version}}


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over``'s leaves onto ``base``; a key ``base`` lacks is kept for the validator to name."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def check_pose(name: str, field: str = "pose") -> str:
    """'auto', 'stub' or a registered pose model; 422 listing the registered ones otherwise."""
    known = sorted({card.name for card in list_pose_models()})
    if name in ("auto", "stub") or name in known:
        return name
    raise ApiError(
        status.HTTP_422_UNPROCESSABLE_CONTENT,
        field,
        f"unknown pose model {name!r}; use 'auto', 'stub' or one of {known} "
        "(register one with `markerflow models add-pose`)",
    )


def require_models(db: Session, trial: Trial, settings: dict[str, Any]) -> None:
    """422 naming the fetch command when the run's enhancer, or (for a trial with videos) its
    pose model, is not installed on this server: refused now rather than failed later."""
    # 'auto' falls back to DEFAULT_ENHANCER when a layout's own choice is not installed.
    asked = settings["enhancer"]["model"]
    name = DEFAULT_ENHANCER if asked == AUTO_ENHANCER else asked
    enhancer = load_registry().get(name, "enhancer")
    if not enhancer.installed():
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "enhancer.model",
            f"enhancer {enhancer.name!r} is not installed on this server; an admin runs "
            "`markerflow models fetch` to install it",
        )
    pose = settings["pose"]["model"]
    if pose == "stub":
        return
    kinds = {u.kind for u in capture.list_uploads(db, trial_id=trial.id)}
    if UploadKind.VIDEO not in kinds:
        return  # 2D keypoints were uploaded: no pose model runs
    try:
        get_pose_model(None if pose == "auto" else pose)
    except PoseModelError:
        what = "no pose model is" if pose == "auto" else f"pose model {pose!r} is not"
        raise ApiError(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "pose.model",
            f"{what} installed on this server, and trial {trial.id} has videos; an admin "
            "registers one with `markerflow models add-pose MODEL.onnx --layout LAYOUT "
            "--name NAME` (or upload 2D keypoints instead)",
        ) from None


def not_ready_reason(db: Session, trial: Trial, cameras: Sequence[str]) -> str | None:
    """Why `trial` cannot be queued with these cameras now, or None if it can."""
    if trial.status in BUSY:
        return f"trial {trial.id} is already {trial.status.value}"
    uploaded = {u.camera for u in capture.list_uploads(db, trial_id=trial.id)}
    missing = [name for name in cameras if name not in uploaded]
    if missing:
        return f"trial {trial.id} has no upload for camera(s) {missing}"
    if trial.status not in READY:
        return f"trial {trial.id} is {trial.status.value}"
    return None


def lock_trial(db: Session, trial: Trial) -> Trial:
    # Row lock on PostgreSQL so two process requests cannot both queue the trial.
    db.refresh(trial, with_for_update=True)
    return trial


def resolve_auto_enhancer(
    db: Session, store: ArtifactStore, trial: Trial, settings: dict[str, Any]
) -> dict[str, Any]:
    """The run's ``{"name", "version"}`` of the enhancer, with ``auto`` resolved now by the
    layout the trial's 2D keypoints will have (pipeline.pose.source_layout) and the rule the
    enhancement step applies (pipeline.enhancement.choice), so the run names it from the start.
    A file that cannot be read leaves ``auto``: its pose step says what is wrong with it."""
    asked = settings["enhancer"]["model"]
    if asked != AUTO_ENHANCER:
        return {"name": asked, "version": load_registry().get(asked, "enhancer").version}
    cameras = settings["selection"]["cameras"]
    uploads = [u for u in capture.list_uploads(db, trial_id=trial.id) if u.camera in cameras]
    kind = "videos" if any(u.kind == UploadKind.VIDEO for u in uploads) else "keypoints"
    paths = [store.path_for(u.storage_key) for u in uploads]
    try:
        layout = expected_layout(kind, paths, settings["pose"]["model"])
    except (PipelineError, OSError):
        return {"name": AUTO_ENHANCER, "version": None}
    name = resolve_enhancer(AUTO_ENHANCER, layout)
    return {"name": name, "version": load_registry().get(name, "enhancer").version}


def queue_trial(
    db: Session,
    store: ArtifactStore,
    trial: Trial,
    *,
    settings: dict[str, Any],
    model_versions: dict[str, Any],
    batch_id: int | None = None,
) -> Run:
    """A new Run for the trial, made its current run at once, and the trial queued, with
    enhancer ``auto`` resolved (`resolve_auto_enhancer`).

    The caller has checked `not_ready_reason`; old runs and their artifacts are kept.
    """
    enhancer = resolve_auto_enhancer(db, store, trial, settings)
    run = runs.create_run(
        db,
        trial,
        pipeline_version=pipeline_version(),
        model_versions={**model_versions, "enhancer": enhancer},
        settings=settings,
        batch_id=batch_id,
        steps=[StepName(n) for n in configured_steps(RunConfig.from_dict(settings))],
    )
    capture.set_trial_status(db, trial, TrialStatus.QUEUED)
    return run


def dispatch_runs(db: Session, dispatcher: Dispatcher, queued: Sequence[Run]) -> dict[int, str]:
    """Enqueue committed runs; {run_id: task_id}. Runs the queue refuses are marked failed
    (and their trials), committed, and answered with 503 once the rest are enqueued."""
    task_ids: dict[int, str] = {}
    refused: list[tuple[Run, DispatchError]] = []
    many = getattr(dispatcher, "enqueue_runs", None)
    if many is not None and len(queued) > 1:
        # One canvas for a session: its dynamic runs follow the static run's scaling.
        try:
            return many([run.id for run in queued])
        except DispatchError as exc:
            log.error("could not enqueue runs %s together: %s", [r.id for r in queued], exc)
            task_ids.update(getattr(exc, "enqueued", {}))  # a partial send is not repeated
    for run in [r for r in queued if r.id not in task_ids]:
        try:
            task_ids[run.id] = dispatcher.enqueue_run(run.id)
        except DispatchError as exc:
            log.error("could not enqueue run %s: %s", run.id, exc)
            refused.append((run, exc))
    if not refused:
        return task_ids
    for run, exc in refused:
        runs.finish_run(db, run, error_type="DispatchError", error_message=str(exc))
        trial = db.get(Trial, run.trial_id)
        if trial is not None and trial.status == TrialStatus.QUEUED:
            capture.set_trial_status(db, trial, TrialStatus.FAILED)
    db.commit()
    ids = [run.id for run, _ in refused]
    raise ApiError(
        status.HTTP_503_SERVICE_UNAVAILABLE,
        None,
        f"the task queue refused run(s) {ids}: {refused[0][1]}; they are marked failed, "
        "retry them with POST /api/v1/runs/{id}/retry",
    )


def requeue(db: Session, run: Run) -> Run:
    """Queue a failed run again (the trial's current one), resuming at its first step not done."""
    trial = lock_trial(db, db.get_one(Trial, run.trial_id))
    if run.status != RunStatus.FAILED:
        raise ApiError(
            status.HTTP_409_CONFLICT, "status", f"run {run.id} is {run.status.value}, not failed"
        )
    if trial.current_run_id != run.id:
        raise ApiError(
            status.HTTP_409_CONFLICT,
            "run_id",
            f"run {run.id} is not trial {trial.id}'s current run ({trial.current_run_id}); "
            "process the trial again instead",
        )
    if trial.status in BUSY:
        raise ApiError(
            status.HTTP_409_CONFLICT, "status", f"trial {trial.id} is already {trial.status.value}"
        )
    runs.requeue_run(db, run)
    capture.set_trial_status(db, trial, TrialStatus.QUEUED)
    return run


def session_cameras(trial: Trial) -> list[str]:
    return camera_names(trial.session.calibration)
