"""Calibration refinement from the subject: bundle adjustment of the cameras' extrinsics on
the person's 2D keypoints over a trial (:mod:`pipeline.calibration.bundle`), on frames
spread over it (at most ``max_views`` views in all), with ``loss_px`` scaled to the image
size as view agreement's threshold is. Intrinsics stay fixed (a moving person's keypoints
are too noisy for focal lengths).

The gauge. Reprojection errors do not change when the whole rig and the points move by a
similarity (7 degrees of freedom: origin, orientation, scale); aniposelib leaves it free.
Here the world frame must stay the calibration's (its floor is the model's ground):

- ``move="outliers"``: only the cameras that stand out (view agreement's ``camera_errors``)
  move; the two or more others keep their calibrated poses and so hold origin, orientation
  and scale. A camera knocked out of place is moved back, and nothing else changes.
- ``move="all"`` (or fewer than two cameras left in place): as is standard, one camera fixed
  plus a fixed baseline (Hartley & Zisserman, sec. 18.6): the *reference* camera (the one
  whose pairs reproject best) keeps its pose, and the *scale* camera (the next best) keeps its
  distance to it, free to turn and to move on that sphere; every other camera is free.

A weak prior keeps each moving camera near its calibration: a camera ``prior_mm`` or
``prior_deg`` away costs as much as one view ``loss_px`` off. Against thousands of views it
moves nothing the views determine (a camera turned 3 deg is found as without it), but it
holds the directions they barely do: two exactly calibrated cameras with 1.5 px of noise
drift 12.1 mm and 0.25 deg without it, 3.3 mm and 0.08 deg with it (mean of 8 noise draws).

A refinement that leaves the rig's median reprojection error no lower is not applied.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.calibration.bundle import WIDE_LOSS, BundleLayout, observations, solve
from pipeline.camera import Camera
from pipeline.errors import CalibrationError, InputShapeError
from pipeline.stage_configs import CalibrationConfig, ViewAgreementConfig
from pipeline.triangulation.dlt import triangulate
from pipeline.triangulation.left_right import fix_left_right
from pipeline.triangulation.view_agreement import REFERENCE_DIAGONAL_PX, camera_errors, pair_errors

#: The refined calibration, kept in the trial's folder (markerflow calibration JSON).
REFINED_CALIBRATION = "calibration_refined.json"
#: Each camera must see at least this many keypoints that another camera sees too.
MIN_OBSERVATIONS = 30


@dataclass(frozen=True, eq=False)
class Refinement:
    """``cameras``: the cameras to triangulate with (the refined ones when ``applied``, the
    calibration's otherwise); ``report``: what was found, for report.json."""

    cameras: tuple[Camera, ...]
    applied: bool
    report: dict[str, Any]


def _rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = (np.trace(a @ b.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def _median(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else float("nan")


def _check(keypoints: np.ndarray, cameras: Sequence[Camera]) -> np.ndarray:
    kp = np.asarray(keypoints, dtype=float)
    if kp.ndim != 4 or kp.shape[3] != 3:
        raise InputShapeError(
            f"keypoints must be (C, T, K, 3) (x px, y px, confidence), got {kp.shape}"
        )
    if kp.shape[0] != len(cameras):
        raise InputShapeError(
            f"{kp.shape[0]} camera views of keypoints but {len(cameras)} cameras; pass the "
            "keypoints of exactly the cameras given, in the same order"
        )
    if len(cameras) < 2:
        raise CalibrationError(
            f"refining a calibration needs at least 2 cameras, got {len(cameras)}; set "
            "calibration.refine to 'off'"
        )
    return kp


def _rig_errors(
    kp: np.ndarray, cameras: Sequence[Camera], min_confidence: float, ratio: float
) -> tuple[dict[str, Any], float]:
    """Per camera its pairs' median reprojection (px) and ratio to the others; the rig's
    median error with every view."""
    pairs = pair_errors(kp, cameras, min_confidence)
    per_camera, _ = camera_errors(pairs, [c.name for c in cameras], ratio)
    every = triangulate(kp[..., :2], kp[..., 2], cameras, min_confidence, None)
    return per_camera, _median(every.view_error_px)


def _frames(kp: np.ndarray, max_views: int) -> np.ndarray:
    """Frames spread over the trial, at most ``max_views`` views (camera x keypoint) in all.
    Bounded by views, not frames: above ~5,000 views (10,000 residuals) numpy's BLAS goes
    multi-threaded, and on a busy 2-core machine LSMR's vector norms got 100x slower (the
    real sample's 100 frames: 6.3 s, against 1.0 s for 60 frames)."""
    C, n, K, _ = kp.shape
    count = min(n, max(2, max_views // (C * K)))
    return np.unique(np.linspace(0, n - 1, count).round().astype(int))


def _prepare(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float,
    cfg: CalibrationConfig,
    views: ViewAgreementConfig,
) -> tuple[np.ndarray, dict[str, Any], float]:
    """The frames used, left/right fixed as the triangulation does, and the rig's errors."""
    kp = _check(keypoints, cameras)
    kp = kp[:, _frames(kp, cfg.max_views)]
    if views.fix_left_right:
        kp, _ = fix_left_right(kp, cameras, min_confidence, views.left_right)
    per_camera, rig = _rig_errors(kp, cameras, min_confidence, cfg.trigger_ratio)
    return kp, per_camera, rig


def _refine(
    kp: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float,
    cfg: CalibrationConfig,
    before: dict[str, Any],
    rig_before: float,
    moving: Sequence[str] = (),
) -> Refinement:
    """``moving``: the cameras that may move (empty: all, the gauge held as in the module
    docstring); when two or more others stay, they hold the world frame and the scale."""
    names = [c.name for c in cameras]
    ranked = sorted(
        range(len(cameras)),
        key=lambda c: (
            not np.isfinite(before[names[c]]["pairs_median_px"]),
            before[names[c]]["pairs_median_px"],
            c,
        ),
    )
    fixed = {c for c, n in enumerate(names) if moving and n not in moving}
    reference = next(c for c in ranked if c in fixed or not fixed)
    scale = None if len(fixed) >= 2 else next(c for c in ranked if c != reference)
    diag = max(float(np.hypot(*c.image_size)) for c in cameras)
    loss_px = cfg.loss_px * max(1.0, diag / REFERENCE_DIAGONAL_PX)
    cam_idx, pt_idx, obs, points = observations(kp, cameras, min_confidence, WIDE_LOSS * loss_px)
    counts = np.bincount(cam_idx, minlength=len(cameras))
    needed = [c for c in range(len(cameras)) if c not in fixed or c in (reference, scale)]
    short = [f"{names[c]} ({counts[c]})" for c in needed if counts[c] < MIN_OBSERVATIONS]
    if short:
        raise CalibrationError(
            f"cannot refine the calibration: camera(s) {', '.join(short)} see fewer than "
            f"{MIN_OBSERVATIONS} confident keypoints that another camera sees too on the "
            f"{kp.shape[1]} frames used; record a trial with the subject in view of every "
            "camera, or set calibration.refine to 'off'"
        )
    problem = BundleLayout(cameras, reference, scale, fixed)
    prior = problem.prior_weights(loss_px, cfg.prior_mm / 1000, np.radians(cfg.prior_deg))
    params = solve(problem, cam_idx, pt_idx, obs, points, loss_px, prior)
    refined = problem.refined(params)
    after, rig_after = _rig_errors(kp, refined, min_confidence, cfg.trigger_ratio)
    applied = bool(rig_after < rig_before)
    roles = {c: "fixed" for c in fixed} | {reference: "reference"}
    if scale is not None:
        roles[scale] = "scale"
    per_camera = {
        n: {
            "role": roles.get(c, "free"),
            "pairs_median_px_before": before[n]["pairs_median_px"],
            "pairs_median_px_after": after[n]["pairs_median_px"],
            "ratio_before": before[n]["ratio_to_others"],
            "ratio_after": after[n]["ratio_to_others"],
            "centre_moved_mm": float(
                1000 * np.linalg.norm(refined[c].centre_m - cameras[c].centre_m)
            ),
            "rotated_deg": _rotation_deg(refined[c].R, cameras[c].R),
        }
        for c, n in enumerate(names)
    }
    report: dict[str, Any] = {
        "applied": applied,
        "frames": int(kp.shape[1]),
        "observations": int(len(cam_idx)),
        "loss_px": loss_px,
        "median_view_px_before": rig_before,
        "median_view_px_after": rig_after,
        "per_camera": per_camera,
    }
    if not applied:
        report["reason"] = "the refined cameras did not lower the median reprojection error"
    return Refinement(tuple(refined) if applied else tuple(cameras), applied, report)


def refine_cameras(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float,
    config: CalibrationConfig | None = None,
    views: ViewAgreementConfig | None = None,
    moving: Sequence[str] = (),
) -> Refinement:
    """``(C, T, K, 3)`` synced keypoints (x, y distorted px, confidence) of ``cameras`` ->
    the refined cameras and the report (module docstring): per camera its pairs' median
    reprojection (px) before and after, and how far its centre moved (mm) and it turned
    (deg). ``moving``: the cameras that may move (empty: all). Left/right labels are fixed
    first (``views.fix_left_right``), as the triangulation does."""
    cfg = config or CalibrationConfig()
    kp, before, rig = _prepare(
        keypoints, cameras, min_confidence, cfg, views or ViewAgreementConfig()
    )
    return _refine(kp, cameras, min_confidence, cfg, before, rig, moving)


def _skipped(reason: str, **extra: Any) -> dict[str, Any]:
    return {"mode": "auto", "applied": False, "reason": reason, **extra}


def refine_if_asked(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float,
    config: CalibrationConfig,
    views: ViewAgreementConfig | None = None,
) -> Refinement:
    """``config.refine``: "off" keeps the cameras; "on" refines; "auto" refines when a
    camera's pairs reproject ``trigger_ratio`` times worse than the pairs without it (three
    cameras or more: view agreement's ``camera_errors``)."""
    cams = tuple(cameras)
    if config.refine == "off":
        return Refinement(cams, False, {"mode": "off", "applied": False})
    kp, before, rig = _prepare(
        keypoints, cameras, min_confidence, config, views or ViewAgreementConfig()
    )
    worse = [n for n, v in before.items() if (v["ratio_to_others"] or 0.0) >= config.trigger_ratio]
    if config.refine == "auto" and not worse:
        why = f"no camera reprojects {config.trigger_ratio:g}x worse than the others"
        ratios = {n: v["ratio_to_others"] for n, v in before.items()}
        return Refinement(cams, False, _skipped(why, ratio_to_others=ratios))
    moving = worse if config.move == "outliers" else []
    try:
        res = _refine(kp, cameras, min_confidence, config, before, rig, moving)
    except CalibrationError as exc:
        if config.refine == "on":
            raise
        # Asked for nothing, auto must not fail the trial: it triangulates as calibrated.
        return Refinement(cams, False, _skipped(str(exc)))
    return Refinement(
        res.cameras, res.applied, {"mode": config.refine, "outliers": worse, **res.report}
    )
