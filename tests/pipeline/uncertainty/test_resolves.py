"""The re-solves' inputs: residuals of the rig's own fit, the variants, their interleaving."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.markers import KEYPOINTS
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.trajectories import MarkerTrajectories
from pipeline.uncertainty.resolves import (
    interleaved,
    reprojection_residuals,
    residual_scale,
    variants,
)


def _views(n_cameras: int, noise_px: float, seed: int = 0) -> tuple[np.ndarray, list]:
    cams = list(virtual_rig(11, n_cameras).cameras)
    kp = synthesize_trial("walk", 11, duration_s=0.5).keypoints_clean
    T = kp.n_frames
    rng = np.random.default_rng(seed)
    views = np.zeros((n_cameras, T, len(KEYPOINTS), 3))
    for c, cam in enumerate(cams):
        uv = cam.project(kp.positions.reshape(-1, 3)).reshape(T, len(KEYPOINTS), 2)
        views[c, ..., :2] = uv + rng.normal(0, noise_px, uv.shape)
        views[c, ..., 2] = 0.9
    return views, cams


def test_residual_scale_undoes_the_dlt_fit() -> None:
    np.testing.assert_allclose(
        residual_scale(np.array([0, 1, 2, 3, 4])), [1, 1, 2, np.sqrt(2), np.sqrt(8 / 5)]
    )


def test_residuals_of_exact_views_vanish_and_noisy_ones_match_their_noise() -> None:
    views, cams = _views(4, 0.0)
    exact = reprojection_residuals(views, cams, 0.2, 15.0)
    assert np.nanmax(np.abs(exact.residual)) < 1e-3
    assert exact.used_fraction() == pytest.approx(np.ones(4))
    views, cams = _views(4, 2.0)
    noisy = reprojection_residuals(views, cams, 0.2, 15.0)
    # Per axis the rescaled residuals have about the noise's own standard deviation.
    assert 1.6 < np.nanstd(noisy.residual) < 2.4
    assert (noisy.median_px() > 1.5).all()


def test_variants_leave_each_camera_out_and_resample_only_seen_views() -> None:
    views, cams = _views(3, 2.0)
    views[1, 5:8, 3] = np.nan  # a keypoint camera 1 did not see
    views[1, 5:8, 3, 2] = 0.0
    fit = reprojection_residuals(views, cams, 0.2, 15.0)
    plan = variants(views, cams, fit, samples=2, seed=0)
    assert [v.label for v in plan] == [
        "baseline",
        "without:cam0",
        "without:cam1",
        "without:cam2",
        "sample:0",
        "sample:1",
    ]
    assert plan[2].cameras == (0, 2) and plan[2].views.shape[0] == 2
    s0, s1 = plan[4].views, plan[5].views
    assert not np.allclose(s0[..., :2], views[..., :2], equal_nan=True)
    assert not np.allclose(s0, s1, equal_nan=True)
    assert np.isnan(s0[1, 5:8, 3, :2]).all()  # unseen stays unseen
    np.testing.assert_array_equal(s0[..., 2], views[..., 2])
    # Twice the same seed, the same draws: a run is reproducible.
    again = variants(views, cams, fit, samples=2, seed=0)
    np.testing.assert_array_equal(again[4].views, s0)
    assert (
        len(
            variants(
                views[:2], cams[:2], reprojection_residuals(views[:2], cams[:2], 0.2, 15), 0, 0
            )
        )
        == 1
    )


def test_interleaved_puts_each_frames_variants_side_by_side() -> None:
    names = ("a",)
    one = MarkerTrajectories.from_array(names, np.arange(5.0).reshape(5, 1, 1).repeat(3, 2), 10.0)
    two = MarkerTrajectories.from_array(names, one.positions + 100.0, 10.0)
    both = interleaved([one, two], np.array([1, 3]))
    np.testing.assert_array_equal(both.positions[:, 0, 0], [1, 101, 3, 103])
    np.testing.assert_allclose(both.times, [0, 0.1, 0.2, 0.3])
