"""How well two calibrated views agree when one is shifted in time: the reprojection curve.

For a lag ``l``, frame ``j`` of the reference view is paired with frame ``j + l`` of the other
view, every keypoint seen by both is triangulated (confidence-weighted two-view DLT) and the
median reprojection error of the pairs is the curve's value at ``l``. The frames paired are
evenly spaced over the overlap, at most ``max_frames`` of them, so the value at a lag does not
depend on which other lags are evaluated: a coarse-to-fine search and a full scan agree
wherever both look.

Each view's unit-norm DLT rows are formed once, as their normal matrices ``r r^T`` per frame
and keypoint (:class:`DltView`); a lag only weights and adds two of them per point, and every
lag asked for is solved at once by :func:`pipeline.triangulation.dlt_normal.normal_points` (the
batched SVD of the DLT, which cost most of the search, without a LAPACK call per point).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.camera import Camera
from pipeline.triangulation.dlt import dlt_rows
from pipeline.triangulation.dlt_normal import normal_points, outer_sym4

#: Points solved per batch, to bound memory on long scans.
_CHUNK_POINTS = 200_000


@dataclass(frozen=True, eq=False)
class DltView:
    """One camera's keypoints ready for the DLT: ``uv`` ``(T, K, 2)`` undistorted px,
    ``weight`` ``(T, K)`` (the confidence; 0 where unseen or below the threshold), ``P``
    ``(3, 4)``, ``normal`` ``(10, T * K)`` per frame and keypoint the unique entries of
    ``r1 r1^T + r2 r2^T`` of its two unit-norm DLT rows
    (:data:`pipeline.triangulation.dlt_normal.SYM4`; 0 where unseen)."""

    uv: np.ndarray
    weight: np.ndarray
    P: np.ndarray
    normal: np.ndarray

    @property
    def n_frames(self) -> int:
        return self.uv.shape[0]


def dlt_view(keypoints: np.ndarray, camera: Camera, min_confidence: float) -> DltView:
    """``(T, K, 3)`` (x, y distorted px, confidence) -> the camera's :class:`DltView`."""
    kp = np.asarray(keypoints, dtype=float)
    T, K, _ = kp.shape
    uv = camera.undistort_points(kp[..., :2].reshape(-1, 2)).reshape(T, K, 2)
    conf = kp[..., 2]
    seen = np.isfinite(uv).all(axis=2) & (conf >= min_confidence)
    P = camera.projection_matrix
    flat = np.where(seen[..., None], uv, 0.0).reshape(-1, 1, 2)
    rows = dlt_rows(flat, seen.reshape(-1, 1), P[None])[:, 0]  # (T * K, 2, 4)
    return DltView(uv, np.where(seen, conf, 0.0), P, np.ascontiguousarray(outer_sym4(rows).T))


def paired_frames(n_ref: int, n_other: int, lag: int, max_frames: int) -> np.ndarray:
    """Reference frames ``(n,)`` paired at ``lag`` (evenly spaced over the overlap)."""
    j0, j1 = max(0, -lag), min(n_ref, n_other - lag)
    if j1 <= j0:
        return np.zeros(0, dtype=int)
    return np.unique(np.linspace(j0, j1 - 1, min(max_frames, j1 - j0)).astype(int))


def reprojection_curve(
    ref: DltView,
    other: DltView,
    lags: Sequence[int],
    min_overlap_frames: int,
    max_frames: int,
    keypoints: np.ndarray | None = None,
) -> np.ndarray:
    """Median two-view reprojection error (px) at each lag ``(L,)``; inf where the views
    overlap in fewer than ``min_overlap_frames`` frames or share fewer points than that.

    ``keypoints``: indices of the keypoints to use (default all).
    """
    lags = [int(v) for v in lags]
    out = np.full(len(lags), np.inf)
    K = ref.uv.shape[1]
    kidx = np.arange(K) if keypoints is None else np.asarray(keypoints)
    w_ref, w_other = ref.weight.reshape(-1), other.weight.reshape(-1)
    batch: list[tuple[int, np.ndarray, np.ndarray]] = []  # (position, ref's, other's points)
    size = 0

    def flush() -> None:
        if not batch:
            return
        a, b = np.concatenate([x[1] for x in batch]), np.concatenate([x[2] for x in batch])
        wa, wb = w_ref[a] ** 2, w_other[b] ** 2
        # The weighted DLT's A^T A: each view's rows scaled by its confidence.
        X = normal_points(
            np.take(ref.normal, a, axis=1) * wa + np.take(other.normal, b, axis=1) * wb
        )
        err = _view_error_px(X, ref, a) + _view_error_px(X, other, b)
        ok = np.isfinite(err) & np.isfinite(X).all(axis=1)
        start = 0
        for pos, ia, _ in batch:
            stop = start + len(ia)
            e = err[start:stop][ok[start:stop]] / 2  # the mean of the two views'
            if e.size >= min_overlap_frames:
                out[pos] = float(np.median(e))
            start = stop
        batch.clear()

    for pos, lag in enumerate(lags):
        j0, j1 = max(0, -lag), min(ref.n_frames, other.n_frames - lag)
        if j1 - j0 < min_overlap_frames:
            continue
        idx = paired_frames(ref.n_frames, other.n_frames, lag, max_frames)
        ia = (idx[:, None] * K + kidx).reshape(-1)  # flat (frame, keypoint) of each view
        ib = ia + lag * K
        both = (w_ref[ia] > 0) & (w_other[ib] > 0)
        batch.append((pos, ia[both], ib[both]))
        size += int(both.sum())
        if size >= _CHUNK_POINTS:
            flush()
            size = 0
    flush()
    return out


def _view_error_px(X: np.ndarray, view: DltView, at: np.ndarray) -> np.ndarray:
    """points ``(N, 3)`` -> ``(N,)`` their reprojection errors in ``view`` against its flat
    points ``at`` (px; inf on or behind the camera, NaN where ``X`` is)."""
    P = view.P
    proj = X @ P[:, :3].T + P[:, 3]
    uv = view.uv.reshape(-1, 2)[at]
    depth = proj[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.hypot(proj[:, 0] / depth - uv[:, 0], proj[:, 1] / depth - uv[:, 1])
    return np.where(depth > 0, err, np.inf)
