"""Where a run's files live: each trial's folder, and the session's model folder.

Per trial, under ``OUT/<trial>/``: ``pose/<camera>.npz`` (2D keypoints), ``keypoints.trc``,
``markers.trc``, ``kinematics.mot`` (dynamic trials), ``report.json``; once per session, under
``OUT/model/``: ``scaled_lstm.osim`` and ``subject_height.json`` (an estimated height).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path

from pipeline.pose.keypoint_files import inspect_keypoints_npz
from pipeline.session import TrialSpec

log = logging.getLogger(__name__)


def trial_dir(out: Path, trial: TrialSpec) -> Path:
    return out / trial.name


def model_dir(out: Path) -> Path:
    return out / "model"


def height_path(out: Path) -> Path:
    """The subject's estimated height, when the session gives none."""
    return model_dir(out) / "subject_height.json"


def subject_height_m(out: Path, given_m: float | None) -> float:
    """The session's height, else the one its first enhancement step estimated (the file at
    :func:`height_path`): what scaling, uncertainty and dynamics take."""
    if given_m is not None:
        return given_m
    return float(json.loads(height_path(out).read_text())["height_m"])


def scaled_model_path(out: Path) -> Path:
    return model_dir(out) / "scaled_lstm.osim"


def pose_layout(out: Path, trial: TrialSpec, cameras: Sequence[str]) -> str | None:
    """The 2D layout the pose step gave those of ``cameras`` it ran for in ``trial``; None
    when there are none (3D keypoints made elsewhere) or they differ (a rig mixing detectors
    has no one layout to choose an enhancer for)."""
    pose = trial_dir(out, trial) / "pose"
    files = [pose / f"{c}.npz" for c in cameras]
    layouts = {inspect_keypoints_npz(f).layout.name for f in files if f.is_file()}
    if len(layouts) > 1:
        log.warning("trial %s mixes 2D layouts %s", trial.name, sorted(layouts))
        return None
    return layouts.pop() if layouts else None
