"""Where a run's files live: each trial's folder, and the session's model folder.

Per trial, under ``OUT/<trial>/``: ``pose/<camera>.npz`` (2D keypoints), ``keypoints.trc``,
``markers.trc``, ``kinematics.mot`` (dynamic trials), ``report.json``; once per session, under
``OUT/model/``: ``scaled_lstm.osim`` and ``subject_height.json`` (an estimated height).
"""

from __future__ import annotations

from pathlib import Path

from pipeline.session import TrialSpec


def trial_dir(out: Path, trial: TrialSpec) -> Path:
    return out / trial.name


def model_dir(out: Path) -> Path:
    return out / "model"


def height_path(out: Path) -> Path:
    """The subject's estimated height, when the session gives none."""
    return model_dir(out) / "subject_height.json"


def scaled_model_path(out: Path) -> Path:
    return model_dir(out) / "scaled_lstm.osim"
