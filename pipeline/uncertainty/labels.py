"""Left/right labels that jump in time in a camera pair's views: the other labelling, re-solved.

With two cameras, a stretch of swapped left/right labels in one view triangulates as well
swapped back in either view: the pair's reprojection says that one view is swapped, never
which (the triangulation step decides by the jumps at the stretch's edges). When it decides
wrong, or misses part of the stretch, the fixed views keep labels that jump: between two
frames a view's lateral keypoints sit far closer to the previous frame's mirrored partners
than to their own. A body's labels do not jump, so the stretches between jumps are labelled
one way or the other with nothing in the views to choose, and the uncertainty step re-solves
the trial with them turned back (the ``relabel`` variant): how far that moves the joint
angles is how far the pair's labelling can be trusted. On synthetic truth (`bench
uncertainty`) this is the pair trial whose error is several times the others'; clean and
correctly fixed trials show no jump.
"""

from __future__ import annotations

import warnings

import numpy as np

from pipeline.filtering.gaps import find_runs
from pipeline.markers import KEYPOINTS
from pipeline.triangulation.left_right import mirror_indices

#: Labels jump between two frames when the lateral keypoints sit this many times closer to
#: the previous frame's mirrored partners than to their own...
JUMP_GAIN = 2.0
#: ...and closer by at least this (px at 1920x1080; scaled with the image diagonal).
JUMP_MIN_PX = 5.0
REFERENCE_DIAGONAL_PX = float(np.hypot(1920, 1080))
#: Stretches shorter than this are left as they are: a frame or two of swapped labels hardly
#: moves a trial's RMSE, and detectors make them on clean views.
MIN_STRETCH_S = 0.1


def label_jumps(uv: np.ndarray, min_px: float = JUMP_MIN_PX) -> np.ndarray:
    """``(T, K, 2)`` one view's keypoints (NaN where unseen) -> ``(T,)`` bool: the labels
    jump between the frame before and this one."""
    K = uv.shape[1]
    mirror = mirror_indices(KEYPOINTS[:K])
    lateral = np.flatnonzero(mirror != np.arange(K))
    now, before = uv[1:, lateral], uv[:-1, lateral]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame with no keypoint: NaN
        keep = np.nanmedian(np.linalg.norm(now - before, axis=-1), axis=1)
        swap = np.nanmedian(np.linalg.norm(uv[1:, mirror[lateral]] - before, axis=-1), axis=1)
    jump = (swap * JUMP_GAIN < keep) & (keep - swap > min_px)
    return np.concatenate([[False], jump])


def mirrored_stretches(jumps: np.ndarray, min_frames: int) -> list[tuple[int, int]]:
    """``(T,)`` label jumps -> the stretches ``[start, stop)`` labelled the other way from
    most of the trial (the minority side of each jump), at least ``min_frames`` long."""
    parity = np.cumsum(jumps) % 2 == 1
    if parity.mean() > 0.5:  # most frames are taken to be labelled right
        parity = ~parity
    return [(int(a), int(b)) for a, b in find_runs(parity) if b - a >= min_frames]


def pair_relabelling(
    views: np.ndarray, min_confidence: float, fps: float, image_diagonal_px: float
) -> dict[int, list[tuple[int, int]]]:
    """``(2, T, K, 3)`` a pair's views -> per camera index, the stretches whose labels jump
    against the rest of the trial (cameras with none left out)."""
    seen = np.isfinite(views[..., :2]).all(axis=-1) & (views[..., 2] >= min_confidence)
    uv = np.where(seen[..., None], views[..., :2], np.nan)
    min_px = JUMP_MIN_PX * max(1.0, image_diagonal_px / REFERENCE_DIAGONAL_PX)
    min_frames = max(2, int(round(MIN_STRETCH_S * fps)))
    out = {}
    for c in range(views.shape[0]):
        runs = mirrored_stretches(label_jumps(uv[c], min_px), min_frames)
        if runs:
            out[c] = runs
    return out


def relabelled(views: np.ndarray, stretches: dict[int, list[tuple[int, int]]]) -> np.ndarray:
    """A copy of ``(C, T, K, 3)`` views with each camera's ``stretches`` mirrored."""
    K = views.shape[2]
    mirror = mirror_indices(KEYPOINTS[:K])
    out = views.copy()
    for c, runs in stretches.items():
        for a, b in runs:
            out[c, a:b] = views[c, a:b][:, mirror]
    return out
