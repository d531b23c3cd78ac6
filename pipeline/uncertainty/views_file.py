"""The views the triangulation step triangulated, kept for the uncertainty step to re-solve.

Light on purpose: the triangulation step writes it, the step table names it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.camera import Camera, cameras_from_dict, cameras_to_dict
from pipeline.errors import PipelineError
from pipeline.io.atomic import atomic_path

VIEWS_FILE = "triangulation_views.npz"
RESULT_FILE = "uncertainty.json"


def save_views(
    path: Path,
    views: np.ndarray,
    cameras: list[str],
    fps: float,
    threshold_px: float,
    calibration: Sequence[Camera] | None = None,
) -> Path:
    """``(C, T, K, 3)`` views (left/right fixed, down-weighted as triangulated) of ``cameras``
    and the rejection threshold they were triangulated with; ``calibration``: the cameras
    they were triangulated with, when these are not the session's (refined from the subject)."""
    extra = {} if calibration is None else {"calibration": json.dumps(cameras_to_dict(calibration))}
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        np.savez(
            fh,
            views=views,
            cameras=np.array(cameras),
            fps=fps,
            threshold_px=threshold_px,
            **extra,
        )
    return path


def view_cameras(path: Path, session_cameras: Sequence[Camera], names: list[str]) -> list[Camera]:
    """The cameras ``names`` were triangulated with: those :func:`save_views` kept (a
    calibration refined from the subject), else the session's."""
    with np.load(path) as doc:
        if "calibration" in doc.files:
            kept = {c.name: c for c in cameras_from_dict(json.loads(str(doc["calibration"])))}
            return [kept[n] for n in names]
    by_name = {c.name: c for c in session_cameras}
    return [by_name[n] for n in names]


def load_views(path: Path) -> tuple[np.ndarray, list[str], float, float]:
    """(views, cameras, fps, threshold_px) as :func:`save_views` wrote them."""
    if not path.is_file():
        raise PipelineError(
            f"{path.name} is missing: the trial was triangulated by an older markerflow; "
            "process it again, or set uncertainty.mode to 'off'"
        )
    with np.load(path) as doc:
        return (
            doc["views"],
            [str(c) for c in doc["cameras"]],
            float(doc["fps"]),
            float(doc["threshold_px"]),
        )
