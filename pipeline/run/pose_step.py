"""One camera's 2D keypoints of a trial, from its video (the pose model) or from keypoint files
made elsewhere (an NPZ, an OpenPose JSON folder or its zip) -> ``pose/<camera>.npz``."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import RunConfig
from pipeline.errors import KeypointFileError, PipelineError
from pipeline.io.atomic import atomic_path
from pipeline.outputs import trial_dir
from pipeline.pose.keypoint_files import (
    read_keypoints_npz,
    read_openpose_json,
    require_detections,
    write_keypoints_npz,
)
from pipeline.pose.keypoint_zip import read_openpose_zip
from pipeline.pose.layouts import get_layout, to_markerflow
from pipeline.pose.result import PoseResult
from pipeline.session import Session, TrialSpec
from pipeline.video import check_matches_calibration, probe_video, read_frames

log = logging.getLogger(__name__)


def _estimator(config: RunConfig):  # -> PoseEstimator
    if config.pose.model == "stub":
        from pipeline.pose.stub import StubDetector

        return StubDetector()
    from pipeline.pose.cards import get_pose_model
    from pipeline.pose.topdown import TopDownPoseEstimator

    return TopDownPoseEstimator(
        get_pose_model(None if config.pose.model == "auto" else config.pose.model)
    )


def step_pose(
    session: Session, trial: TrialSpec, camera: str, out: Path, config: RunConfig
) -> dict[str, Any]:
    """2D keypoints of one camera -> ``pose/<camera>.npz``."""
    source = trial.sources[camera]
    cam = next(c for c in session.cameras if c.name == camera)
    notes: list[str] = []
    if trial.source_kind == "videos":
        info = probe_video(source, camera)
        size_note = check_matches_calibration(info, cam.image_size, camera)
        if size_note:
            log.warning(size_note)
            notes.append(size_note)
        result = _estimator(config).estimate(read_frames(source))
        result = PoseResult(result.keypoints, result.layout, result.source, info.fps, result.boxes)
    else:
        result = _read_keypoint_source(source, trial, camera, out)
    kind = "video" if trial.source_kind == "videos" else "keypoints"
    require_detections(result, camera, f"trial {trial.name}'s {kind} {source.name}")
    path = trial_dir(out, trial) / "pose" / f"{camera}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_keypoints_npz(path, result)
    return {
        "camera": camera,
        "frames": int(result.keypoints.shape[0]),
        "fps": result.fps,
        "source": result.source,
        "layout": result.layout.name,
        "warnings": notes,
    }


def _read_keypoint_source(source: Path, trial: TrialSpec, camera: str, out: Path) -> PoseResult:
    """A camera's keypoint file made elsewhere; its errors name the camera (in the service
    the file's own name is a storage key)."""
    try:
        if source.is_dir():
            return read_openpose_json(source, trial.layout, trial.fps)
        if source.suffix.lower() == ".zip":
            return read_openpose_zip(source, trial.layout, trial.fps)
        result = with_trial_fps(read_keypoints_npz(source), trial, camera)
    except KeypointFileError as exc:
        raise KeypointFileError(f"camera {camera}, trial {trial.name}: {exc}") from exc
    _keep_people(source, trial_dir(out, trial) / "pose" / f"{camera}_people.npy")
    return result


def with_trial_fps(result: PoseResult, trial: TrialSpec, camera: str) -> PoseResult:
    """An NPZ's own frame rate, else the trial's ``fps``; the two must agree when both exist."""
    if trial.fps is None:
        return result
    if result.fps is None:
        return replace(result, fps=trial.fps)
    if abs(result.fps - trial.fps) > 0.01 * trial.fps:
        raise PipelineError(
            f"trial {trial.name}: {camera}'s keypoints say {result.fps:g} fps but session.json "
            f"says {trial.fps:g}; remove the trial's fps or fix the file"
        )
    return result


def _keep_people(source: Path, dest: Path) -> None:
    """Save a multi-person NPZ's candidates ``(T, P, 20, 3)`` for cross-camera selection."""
    with np.load(source, allow_pickle=False) as data:
        raw = np.asarray(data["keypoints"], dtype=float)
        layout = get_layout(str(data["layout"]))
    if raw.ndim != 4:
        dest.unlink(missing_ok=True)
        return
    with atomic_path(dest) as tmp:
        np.save(tmp, to_markerflow(raw, layout))
