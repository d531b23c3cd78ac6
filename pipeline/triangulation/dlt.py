"""Multi-view triangulation of 2D keypoints: confidence-weighted DLT with view rejection.

Every frame and keypoint is solved at once: the ``(T*K, 2C, 4)`` DLT systems are stacked
and solved with one batched SVD. Each view contributes two rows ``u P3 - P1`` and
``v P3 - P2`` in undistorted pixels, scaled to unit norm (so the algebraic error is close
to the image error) and then by the detection confidence, as in Pose2Sim.

Reprojection errors are measured in undistorted pixels, the space the DLT works in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from pipeline.camera import Camera
from pipeline.errors import InputShapeError, TriangulationError
from pipeline.triangulation.dlt_normal import normal_points, outer_sym4

#: Two cameras closer than this see from one place: no depth can come from the pair.
MIN_CAMERA_SPACING_M = 0.01


def check_camera_spacing(cameras: Sequence[Camera], source: str = "calibration") -> None:
    """TriangulationError naming the first two ``cameras`` whose centres are under
    :data:`MIN_CAMERA_SPACING_M` apart (a camera entered twice, or its extrinsics copied):
    rays from one point meet nowhere, and every later step fails for the wrong reason."""
    centres = [cam.centre_m for cam in cameras]
    for i, j in combinations(range(len(cameras)), 2):
        gap = float(np.linalg.norm(centres[i] - centres[j]))
        if not gap >= MIN_CAMERA_SPACING_M:
            a, b = cameras[i].name, cameras[j].name
            raise TriangulationError(
                f"{source}: cameras {a} and {b} are at the same place ({gap * 1000:.1f} mm "
                f"apart; at least {MIN_CAMERA_SPACING_M * 1000:.0f} mm are needed to "
                f"triangulate); one camera's extrinsics were likely copied to the other: "
                f"recalibrate {b} or fix its R and t"
            )


@dataclass(frozen=True, eq=False)
class Triangulation:
    """points ``(T, K, 3)`` m, NaN where fewer than 2 views remain; reprojection_error_px
    ``(T, K)`` mean over the used views (NaN with no point); n_views ``(T, K)`` int;
    views_used ``(C, T, K)`` bool; view_error_px ``(C, T, K)`` each used view's error (NaN
    where unused); flagged ``(T, K)`` bool: kept although its last two views disagree by
    more than the threshold (``keep_disagreeing``)."""

    points: np.ndarray
    reprojection_error_px: np.ndarray
    n_views: np.ndarray
    views_used: np.ndarray
    view_error_px: np.ndarray | None = None
    flagged: np.ndarray | None = None


def _check_inputs(
    points_2d: np.ndarray, confidence: np.ndarray, cameras: Sequence[Camera]
) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points_2d, dtype=float)
    conf = np.asarray(confidence, dtype=float)
    if pts.ndim != 4 or pts.shape[3] != 2:
        raise InputShapeError(f"points_2d must be (C, T, K, 2) pixels, got {pts.shape}")
    if conf.shape != pts.shape[:3]:
        raise InputShapeError(f"confidence must be {pts.shape[:3]} (C, T, K), got {conf.shape}")
    if len(cameras) != pts.shape[0]:
        raise InputShapeError(
            f"{pts.shape[0]} camera views of 2D points but {len(cameras)} cameras"
        )
    if pts.shape[0] < 2:
        raise TriangulationError(f"triangulation needs at least 2 cameras, got {pts.shape[0]}")
    check_camera_spacing(cameras)
    return pts, conf


def dlt_rows(uv: np.ndarray, used: np.ndarray, P: np.ndarray) -> np.ndarray:
    """uv ``(N, C, 2)`` undistorted px, used ``(N, C)``, P ``(C, 3, 4)`` -> the DLT rows
    ``(N, C, 2, 4)``, each scaled to unit norm; zero where a view is unused."""
    rows = uv[:, :, :, None] * P[None, :, 2:3, :] - P[None, :, :2, :]
    norms = np.linalg.norm(rows, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(used[:, :, None, None], rows / norms, 0.0)


def solve_weighted_dlt(rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """rows ``(N, C, 2, 4)``, weights ``(N, C)`` -> points ``(N, 3)`` (NaN if degenerate): the
    weighted DLT point, the SVD's to about 1e-12 (tests/pipeline/triangulation/test_dlt.py)."""
    n = rows.shape[0]
    if n == 0:  # nothing seen in two views (a camera that detected nobody)
        return np.empty((0, 3))
    A = (rows * weights[:, :, None, None]).reshape(n, -1, 4)
    # The smallest right singular vector of A is the smallest eigenvector of A^T A: solved
    # for all points at once (pipeline.triangulation.dlt_normal), without a LAPACK call each.
    return normal_points(np.ascontiguousarray(outer_sym4(A).T))


def view_errors_px(X: np.ndarray, P: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """points ``(N, 3)``, P ``(C, 3, 4)``, uv ``(N, C, 2)`` -> errors ``(N, C)`` px.

    A point on or behind a camera gets an infinite error in that view.
    """
    proj = np.einsum("cij,nj->nci", P[:, :, :3], X) + P[None, :, :, 3]
    depth = proj[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.linalg.norm(proj[..., :2] / depth[..., None] - uv, axis=-1)
    return np.where(depth > 0, err, np.inf)


def mean_view_error(err: np.ndarray, used: np.ndarray) -> np.ndarray:
    """``(N, C)`` errors and use mask -> ``(N,)`` mean over used views (inf if any is inf)."""
    with np.errstate(invalid="ignore"):
        total = np.where(used, err, 0.0).sum(axis=1)
    return total / np.maximum(used.sum(axis=1), 1)


def triangulate(
    points_2d: np.ndarray,
    confidence: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float = 0.3,
    max_reproj_px: float | None = 15.0,
    keep_disagreeing: bool = False,
) -> Triangulation:
    """2D keypoints ``(C, T, K, 2)`` distorted pixels + confidence ``(C, T, K)`` -> 3D.

    Views below ``min_confidence`` or with NaN coordinates are dropped. With 3 or more
    views, while a point's worst view error exceeds ``max_reproj_px`` (``None``: never), the
    view whose removal leaves the smallest mean error is dropped, down to 2 views. A point
    whose 2 remaining views still disagree by more than the threshold is NaN: one of them is
    a wrong detection, and there is no telling which; with ``keep_disagreeing`` it is kept
    and flagged instead, for the caller to interpolate or down-weight.
    """
    pts, conf = _check_inputs(points_2d, confidence, cameras)
    C, T, K = conf.shape
    n = T * K
    uv = np.stack([cam.undistort_points(pts[c].reshape(n, 2)) for c, cam in enumerate(cameras)])
    uv = uv.transpose(1, 0, 2)  # (N, C, 2)
    conf = conf.reshape(C, n).T  # (N, C)
    used = np.all(np.isfinite(uv), axis=2) & (conf >= min_confidence)

    P = np.stack([cam.projection_matrix for cam in cameras])  # (C, 3, 4)
    rows = dlt_rows(uv, used, P)
    weights = np.where(used, conf, 0.0)

    solvable = used.sum(axis=1) >= 2
    X = np.full((n, 3), np.nan)
    err = np.full((n, C), np.inf)
    if solvable.any():
        X[solvable] = solve_weighted_dlt(rows[solvable], weights[solvable])
        err[solvable] = view_errors_px(X[solvable], P, uv[solvable])

    for _ in range(C - 2 if max_reproj_px is not None else 0):
        worst = np.where(used, err, 0.0).max(axis=1)
        bad = np.flatnonzero(solvable & (used.sum(axis=1) >= 3) & (worst > max_reproj_px))
        if bad.size == 0:
            break
        current = mean_view_error(err[bad], used[bad])
        trial_X = np.full((C, bad.size, 3), np.nan)
        trial_err = np.full((C, bad.size, C), np.inf)
        trial_mean = np.full((C, bad.size), np.inf)
        for c in range(C):  # leave one camera out, vectorized over the flagged points
            keep = used[bad].copy()
            keep[:, c] = False
            cand = used[bad, c]
            if not cand.any():
                continue
            w = np.where(keep, weights[bad], 0.0)
            trial_X[c, cand] = solve_weighted_dlt(rows[bad][cand], w[cand])
            trial_err[c, cand] = view_errors_px(trial_X[c, cand], P, uv[bad][cand])
            trial_mean[c, cand] = mean_view_error(trial_err[c, cand], keep[cand])
        best = np.argmin(trial_mean, axis=0)
        pick = np.arange(bad.size)
        helps = trial_mean[best, pick] < current
        idx = bad[helps]
        used[idx, best[helps]] = False
        X[idx] = trial_X[best[helps], pick[helps]]
        err[idx] = trial_err[best[helps], pick[helps]]

    mean_err = mean_view_error(err, used)
    lost = ~solvable | ~np.isfinite(mean_err)
    flagged = np.zeros(n, dtype=bool)
    if max_reproj_px is not None:
        # Still inconsistent with only 2 views left: no way to tell which view is wrong.
        worst = np.where(used, err, 0.0).max(axis=1)
        flagged = ~lost & (used.sum(axis=1) == 2) & (worst > max_reproj_px)
        if not keep_disagreeing:
            lost |= flagged
            flagged[:] = False
    X[lost] = np.nan
    mean_err[lost] = np.nan
    n_views = np.where(lost, 0, used.sum(axis=1))
    used[lost] = False
    view_err = np.where(used, err, np.nan)
    return Triangulation(
        points=X.reshape(T, K, 3),
        reprojection_error_px=mean_err.reshape(T, K),
        n_views=n_views.reshape(T, K),
        views_used=used.T.reshape(C, T, K),
        view_error_px=view_err.T.reshape(C, T, K),
        flagged=flagged.reshape(T, K),
    )
