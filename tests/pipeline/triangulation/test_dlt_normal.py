"""The bulk DLT solver (the triangulation's and the lag search's) gives the batched SVD's
points and curve."""

import numpy as np
import pytest

from pipeline.stage_configs import SyncConfig
from pipeline.sync.lag_scan import dlt_view, paired_frames, reprojection_curve
from pipeline.synthetic.rig import trial_offsets
from pipeline.triangulation.dlt import (
    dlt_rows,
    mean_view_error,
    solve_weighted_dlt,
    view_errors_px,
)
from pipeline.triangulation.dlt_normal import SYM4, normal_points, smallest_eigenvector
from tests.pipeline.sync.test_calibrated import recorded


def _sym(M: np.ndarray) -> np.ndarray:
    return np.stack([M[:, i, j] for i, j in SYM4])


@pytest.mark.parametrize("gap", [1e-8, 1e-3, 0.3, 0.9, 1.0])
def test_smallest_eigenvector_is_lapacks(gap: float) -> None:
    """Eigenvalue ratios from well separated to equal (the ``eigh`` fallback's case)."""
    rng = np.random.default_rng(7)
    n = 3000
    Q = np.linalg.qr(rng.normal(size=(n, 4, 4)))[0]
    lam = np.stack([np.full(n, gap), np.ones(n), rng.uniform(1, 3, n), rng.uniform(3, 9, n)], 1)
    M = np.einsum("nij,nj,nkj->nik", Q, lam, Q)
    h = smallest_eigenvector(_sym(M))
    assert np.allclose(np.linalg.norm(h, axis=0), 1.0)
    # Rayleigh quotient: the smallest eigenvalue (any vector of its eigenspace when equal)
    rq = np.einsum("in,nij,jn->n", h, M, h)
    assert np.allclose(rq, gap, rtol=1e-9, atol=1e-14)
    if gap < 0.5:
        cos = np.abs(np.einsum("in,ni->n", h, Q[:, :, 0]))
        assert np.allclose(cos, 1.0, atol=1e-12)


def test_degenerate_and_non_finite_matrices() -> None:
    M = np.zeros((3, 4, 4))
    M[1] = np.diag([0.0, 0.0, 1.0, 2.0])  # rank 2: any unit vector of the null space
    M[2] = np.nan
    h = smallest_eigenvector(_sym(M))
    assert np.all(np.isfinite(h[:, :2])) and np.allclose(np.linalg.norm(h[:, :2], axis=0), 1)
    assert np.allclose(h[2:, 1], 0.0)
    assert np.isnan(h[:, 2]).all()
    assert smallest_eigenvector(np.zeros((10, 0))).shape == (4, 0)


def _svd_curve(ref, other, lags, min_overlap, max_frames):
    """The curve as it was computed before: one batched SVD of the weighted DLT per lag."""
    P = np.stack([ref.P, other.P])
    out = []
    for lag in lags:
        idx = paired_frames(ref.n_frames, other.n_frames, lag, max_frames)
        w = np.stack([ref.weight[idx], other.weight[idx + lag]], axis=-1)
        both = (w > 0).all(axis=-1)
        uv = np.stack([ref.uv[idx], other.uv[idx + lag]], axis=2)[both]
        used = np.ones(w[both].shape, dtype=bool)
        X = solve_weighted_dlt(dlt_rows(uv, used, P), w[both])
        err = mean_view_error(view_errors_px(X, P, uv), used)
        e = err[np.isfinite(err) & np.isfinite(X).all(axis=1)]
        out.append(float(np.median(e)) if e.size >= min_overlap else np.inf)
    return np.array(out)


@pytest.mark.parametrize("motion,seed", [("walk", 2), ("squat", 1)])
def test_the_curve_is_the_batched_svds(motion: str, seed: int) -> None:
    kps, cams = recorded(motion, seed, 3, trial_offsets(seed, motion, 3))
    cfg = SyncConfig()
    views = [dlt_view(k, c, cfg.min_confidence) for k, c in zip(kps, cams, strict=True)]
    lags = list(range(-cfg.max_lag_frames, cfg.max_lag_frames + 1, 3))
    for other in views[1:]:
        new = reprojection_curve(views[0], other, lags, cfg.min_overlap_frames, 150)
        old = _svd_curve(views[0], other, lags, cfg.min_overlap_frames, 150)
        assert np.isfinite(new).sum() > len(lags) // 2
        assert np.array_equal(np.isfinite(new), np.isfinite(old))
        fin = np.isfinite(old)
        np.testing.assert_allclose(new[fin], old[fin], rtol=1e-9)


def test_points_are_the_svds_on_matched_views() -> None:
    kps, cams = recorded("walk", 3, 2, (0, 0))
    views = [dlt_view(k, c, 0.3) for k, c in zip(kps, cams, strict=True)]
    a = np.flatnonzero((views[0].weight > 0).reshape(-1) & (views[1].weight > 0).reshape(-1))
    w = np.stack([views[0].weight.reshape(-1)[a], views[1].weight.reshape(-1)[a]], axis=1)
    m = views[0].normal[:, a] * w[:, 0] ** 2 + views[1].normal[:, a] * w[:, 1] ** 2
    uv = np.stack([v.uv.reshape(-1, 2)[a] for v in views], axis=1)
    P = np.stack([v.P for v in views])
    ref = _svd_points(dlt_rows(uv, np.ones(w.shape, dtype=bool), P), w)
    np.testing.assert_allclose(normal_points(m), ref, rtol=0, atol=1e-9)  # metres


def _svd_points(rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The weighted DLT by LAPACK's batched SVD: the reference the bulk solver must match."""
    A = (rows * weights[:, :, None, None]).reshape(len(rows), -1, 4)
    h = np.linalg.svd(A, full_matrices=False)[2][:, -1, :]
    return h[:, :3] / h[:, 3:]


@pytest.mark.parametrize("n_cams", [2, 3, 4])
def test_the_triangulations_dlt_is_the_svds_for_any_number_of_views(n_cams: int) -> None:
    """solve_weighted_dlt (every triangulation) on real-looking views: a synthetic walk seen
    by 2-4 cameras with 2 px noise and uneven confidences, some views dropped."""
    kps, cams = recorded("walk", 5, n_cams, (0,) * n_cams)
    rng = np.random.default_rng(n_cams)
    uv = np.stack(
        [c.undistort_points(k[..., :2].reshape(-1, 2)) for k, c in zip(kps, cams, strict=True)],
        axis=1,
    )
    uv = uv + rng.normal(0, 2.0, uv.shape)
    conf = rng.uniform(0.3, 1.0, uv.shape[:2])
    used = np.isfinite(uv).all(axis=2) & (rng.uniform(size=conf.shape) > 0.15)
    keep = used.sum(axis=1) >= 2
    P = np.stack([c.projection_matrix for c in cams])
    rows = dlt_rows(uv[keep], used[keep], P)
    w = np.where(used[keep], conf[keep], 0.0)
    np.testing.assert_allclose(solve_weighted_dlt(rows, w), _svd_points(rows, w), rtol=0, atol=1e-9)
