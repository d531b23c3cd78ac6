"""How well two calibrated views agree when one is shifted in time: the reprojection curve.

For a lag ``l``, frame ``j`` of the reference view is paired with frame ``j + l`` of the other
view, every keypoint seen by both is triangulated (confidence-weighted two-view DLT) and the
median reprojection error of the pairs is the curve's value at ``l``. The frames paired are
evenly spaced over the overlap, at most ``max_frames`` of them, so the value at a lag does not
depend on which other lags are evaluated: a coarse-to-fine search and a full scan agree
wherever both look. Every lag asked for is solved in one batched SVD.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.camera import Camera
from pipeline.triangulation.dlt import dlt_rows, mean_view_error, solve_weighted_dlt, view_errors_px

#: Points solved per batch, to bound memory on long scans.
_CHUNK_POINTS = 200_000


@dataclass(frozen=True, eq=False)
class DltView:
    """One camera's keypoints ready for the DLT: ``uv`` ``(T, K, 2)`` undistorted px,
    ``weight`` ``(T, K)`` (the confidence; 0 where unseen or below the threshold), ``P``
    ``(3, 4)``."""

    uv: np.ndarray
    weight: np.ndarray
    P: np.ndarray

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
    return DltView(uv, np.where(seen, conf, 0.0), camera.projection_matrix)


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
    kidx = np.arange(ref.uv.shape[1]) if keypoints is None else np.asarray(keypoints)
    P = np.stack([ref.P, other.P])
    batch: list[tuple[int, np.ndarray, np.ndarray]] = []
    size = 0

    def flush() -> None:
        if not batch:
            return
        uv = np.concatenate([b[1] for b in batch])  # (N, 2, 2)
        w = np.concatenate([b[2] for b in batch])  # (N, 2)
        used = np.ones(w.shape, dtype=bool)
        X = solve_weighted_dlt(dlt_rows(uv, used, P), w)
        err = mean_view_error(view_errors_px(X, P, uv), used)
        ok = np.isfinite(err) & np.isfinite(X).all(axis=1)
        ends = np.cumsum([len(b[1]) for b in batch])
        starts = np.concatenate([[0], ends[:-1]])
        for (pos, _, _), a, b in zip(batch, starts, ends, strict=True):
            e = err[a:b][ok[a:b]]
            if e.size >= min_overlap_frames:
                out[pos] = float(np.median(e))
        batch.clear()

    for pos, lag in enumerate(lags):
        j0, j1 = max(0, -lag), min(ref.n_frames, other.n_frames - lag)
        if j1 - j0 < min_overlap_frames:
            continue
        idx = paired_frames(ref.n_frames, other.n_frames, lag, max_frames)
        w = np.stack([ref.weight[idx][:, kidx], other.weight[idx + lag][:, kidx]], axis=-1)
        both = (w > 0).all(axis=-1)  # (n, k)
        uv = np.stack([ref.uv[idx][:, kidx], other.uv[idx + lag][:, kidx]], axis=2)
        batch.append((pos, uv[both], w[both]))
        size += int(both.sum())
        if size >= _CHUNK_POINTS:
            flush()
            size = 0
    flush()
    return out
