"""Triangulating a real trial, whose views disagree by 10-20 px: degrade, don't drop.

On a real recording (calibration drift, detector bias, 1920-px frames) two views of a
keypoint often miss each other by more than Pose2Sim's 15 px. So, for one synced trial:

1. Each view's left/right labelling is checked and fixed (:mod:`pipeline.triangulation.left_right`).
2. The rejection threshold comes from the session itself: ``max_reproj_px`` scaled to the
   image size (15 px at 1920x1080), or ``error_multiple`` times the median view error when
   every view is used, whichever is larger.
3. Views beyond the threshold are dropped down to two (confidence-weighted DLT); a point whose
   last two views still disagree is kept and flagged, not deleted. Short flagged stretches
   (``max_flagged_gap_s``) are interpolated from the good frames around them; longer ones
   keep their flagged values.
4. A camera whose pairs reproject ``outlier_ratio`` times worse than the pairs without it is
   named in the report (its calibration or its detector is likely off) and its views are
   down-weighted by that ratio.
5. Two cameras whose views reproject far better exchanged are named in the report's
   warnings (:func:`swapped_cameras`): the keypoints went to the wrong camera.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from pipeline.camera import Camera
from pipeline.filtering.gaps import fill_short_gaps, find_runs
from pipeline.stage_configs import ViewAgreementConfig
from pipeline.triangulation.dlt import triangulate
from pipeline.triangulation.left_right import fix_left_right

#: The image diagonal at which ``max_reproj_px`` applies as given (1920x1080).
REFERENCE_DIAGONAL_PX = float(np.hypot(1920, 1080))


@dataclass(frozen=True, eq=False)
class TrialPoints:
    """points ``(T, K, 3)`` m (NaN only where fewer than two views saw a keypoint); flagged
    ``(T, K)``: views disagree there; ``report``: what was found, for report.json."""

    points: np.ndarray
    flagged: np.ndarray
    report: dict[str, Any]
    #: ``(C, T, K, 3)`` the views as triangulated: left/right fixed, outlier cameras'
    #: confidence lowered (pipeline.uncertainty resamples these); ``threshold_px`` the
    #: rejection threshold used.
    views: np.ndarray | None = None
    threshold_px: float | None = None


def _median(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else float("nan")


def pair_errors(
    keypoints: np.ndarray, cameras: Sequence[Camera], min_confidence: float
) -> dict[tuple[int, int], float]:
    """Median two-view reprojection error (px) of every camera pair ``(i, j)``, ``i < j``."""
    out = {}
    for i, j in combinations(range(len(cameras)), 2):
        sub = keypoints[[i, j]]
        tri = triangulate(sub[..., :2], sub[..., 2], [cameras[i], cameras[j]], min_confidence, None)
        out[(i, j)] = _median(tri.reprojection_error_px)
    return out


def camera_errors(
    pairs: dict[tuple[int, int], float], names: Sequence[str], outlier_ratio: float
) -> tuple[dict[str, Any], list[str]]:
    """Per camera: the median error of the pairs it is in, over that of the pairs it is not
    in; a camera whose pairs are all worse stands out (three cameras or more), since a bad
    camera spoils every pair it is in and no other."""
    out: dict[str, Any] = {}
    warn: list[str] = []
    for c, name in enumerate(names):
        mine = [e for p, e in pairs.items() if c in p and np.isfinite(e)]
        rest = [e for p, e in pairs.items() if c not in p and np.isfinite(e)]
        own = float(np.median(mine)) if mine else float("nan")
        ratio = own / float(np.median(rest)) if rest and mine else None
        out[name] = {"pairs_median_px": own, "ratio_to_others": ratio}
        if ratio is not None and ratio > outlier_ratio:
            warn.append(
                f"camera {name} reprojects {ratio:.1f}x worse than the others ({own:.1f} px "
                f"in its pairs vs {np.median(rest):.1f} px); check its calibration"
            )
    return out, warn


#: Two cameras' views are reported swapped when exchanging them reprojects this many times
#: better than as named...
SWAP_GAIN = 3.0
#: ...and the rig as named reprojects worse than this (px): a fine rig has nothing to find.
SWAP_MIN_PX = 1.0
#: The worst pairs tried, on this many frames spread over the trial (enough for a median).
SWAP_PAIRS_TRIED = 3
SWAP_FRAMES = 300


def swapped_cameras(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    pairs: dict[tuple[int, int], float],
    min_confidence: float,
) -> dict[str, Any] | None:
    """``(C, T, K, 3)`` keypoints -> the two cameras whose views look exchanged (a video or
    keypoint file given to the wrong camera, or two names swapped in the calibration), or
    None: of the ``SWAP_PAIRS_TRIED`` worst-reprojecting ``pairs``, the one whose exchange
    lowers the rig's median reprojection error the most, if by ``SWAP_GAIN`` times."""
    ranked = sorted(((e, p) for p, e in pairs.items() if np.isfinite(e)), reverse=True)
    n_frames = keypoints.shape[1]
    frames = np.unique(np.linspace(0, n_frames - 1, min(n_frames, SWAP_FRAMES)).astype(int))
    kp = keypoints[:, frames]

    def rig_px(order: list[int]) -> float:
        views = kp[order]
        return _median(
            triangulate(
                views[..., :2], views[..., 2], cameras, min_confidence, None
            ).reprojection_error_px
        )

    as_named = rig_px(list(range(len(cameras))))
    if not ranked or not as_named > SWAP_MIN_PX:
        return None
    best: tuple[float, int, int] | None = None
    for _, (i, j) in ranked[:SWAP_PAIRS_TRIED]:
        order = list(range(len(cameras)))
        order[i], order[j] = j, i
        swapped = rig_px(order)
        if swapped * SWAP_GAIN < as_named and (best is None or swapped < best[0]):
            best = (swapped, i, j)
    if best is None:
        return None
    swapped, i, j = best
    return {
        "cameras": [cameras[i].name, cameras[j].name],
        "as_named_px": as_named,
        "swapped_px": swapped,
    }


def _interpolate_flagged(
    points: np.ndarray, flagged: np.ndarray, max_gap_frames: int
) -> tuple[np.ndarray, np.ndarray]:
    """Replace short flagged stretches by interpolation from unflagged frames -> (points,
    ``(T, K)`` bool interpolated)."""
    T, K, _ = points.shape
    blank = points.copy()
    blank[flagged] = np.nan
    filled, was = fill_short_gaps(blank.reshape(T, K * 3), max_gap_frames, "pchip")
    filled = filled.reshape(T, K, 3)
    interpolated = flagged & was.reshape(T, K, 3)[..., 0]
    out = points.copy()
    out[interpolated] = filled[interpolated]
    return out, interpolated


def triangulate_trial(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    fps: float,
    min_confidence: float,
    max_reproj_px: float,
    config: ViewAgreementConfig | None = None,
) -> TrialPoints:
    """``(C, T, K, 3)`` synced keypoints (x, y distorted px, confidence) -> 3D points."""
    cfg = config or ViewAgreementConfig()
    names = [c.name for c in cameras]
    kp = np.asarray(keypoints, dtype=float)
    swaps = np.zeros(kp.shape[:2], dtype=bool)
    if cfg.fix_left_right:
        kp, swaps = fix_left_right(kp, cameras, min_confidence, cfg.left_right)
    pairs = pair_errors(kp, cameras, min_confidence)
    per_camera, warn = camera_errors(pairs, names, cfg.outlier_ratio)
    swap = swapped_cameras(np.asarray(keypoints, dtype=float), cameras, pairs, min_confidence)
    if swap is not None:
        a, b = swap["cameras"]
        warn.append(
            f"cameras {a} and {b} look swapped: their keypoints reproject "
            f"{swap['as_named_px']:.1f} px as named but {swap['swapped_px']:.1f} px exchanged; "
            f"check which video or keypoint file went to {a} and which to {b}, or the "
            "calibration's camera names"
        )
    weighted = kp.copy()
    for c, name in enumerate(names):  # a camera that stands out counts less, never nothing
        ratio = per_camera[name]["ratio_to_others"]
        if ratio is not None and ratio > cfg.outlier_ratio:
            conf = weighted[c, ..., 2]
            weighted[c, ..., 2] = np.where(
                conf >= min_confidence, np.maximum(conf / ratio, min_confidence), conf
            )
    uv, conf = weighted[..., :2], weighted[..., 2]
    every = triangulate(uv, conf, cameras, min_confidence, None)
    diag = max(float(np.hypot(*c.image_size)) for c in cameras)
    image_px = max_reproj_px * max(1.0, diag / REFERENCE_DIAGONAL_PX)
    median_view = _median(every.view_error_px)
    threshold = image_px
    if np.isfinite(median_view):
        threshold = max(image_px, cfg.error_multiple * median_view)
    tri = triangulate(uv, conf, cameras, min_confidence, threshold, keep_disagreeing=True)
    max_gap = int(np.floor(cfg.max_flagged_gap_s * fps + 1e-9))
    points, interpolated = _interpolate_flagged(tri.points, tri.flagged, max_gap)
    for c, name in enumerate(names):
        per_camera[name]["views_used"] = float(tri.views_used[c].mean())
    err = tri.reprojection_error_px[np.isfinite(tri.reprojection_error_px)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        report = {
            "reprojection_px": {
                "mean": float(err.mean()) if err.size else None,
                "p95": float(np.percentile(err, 95)) if err.size else None,
            },
            "views_per_point_mean": float(tri.n_views.mean()),
            "threshold_px": float(threshold),
            "threshold_from": {"image_px": image_px, "median_view_px": median_view},
            "per_camera": per_camera,
            "pairs_px": {f"{names[i]}+{names[j]}": e for (i, j), e in pairs.items()},
            "warnings": warn,
            "swapped_cameras": swap,
            "flagged_points": int(tri.flagged.sum()),
            "flagged_frames": int(tri.flagged.any(axis=1).sum()),
            "interpolated_points": int(interpolated.sum()),
            "left_right_swaps": {
                name: {"frames": int(swaps[c].sum()), "stretches": find_runs(swaps[c])}
                for c, name in enumerate(names)
            },
        }
    return TrialPoints(points, tri.flagged & ~interpolated, report, weighted, float(threshold))
