"""Left/right labels that jump in a pair's views: found on synthetic views with a stretch
swapped, not on clean ones, and turned back by the relabelled copy."""

from __future__ import annotations

import numpy as np

from pipeline.markers import KEYPOINTS
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.triangulation.left_right import mirror_indices
from pipeline.uncertainty.labels import (
    label_jumps,
    mirrored_stretches,
    pair_relabelling,
    relabelled,
)

FPS = 60.0


def _pair_views(noise_px: float = 2.0) -> np.ndarray:
    cams = list(virtual_rig(11, 2).cameras)
    kp = synthesize_trial("walk", 11, duration_s=2.0).keypoints_clean
    T = kp.n_frames
    rng = np.random.default_rng(0)
    views = np.zeros((2, T, len(KEYPOINTS), 3))
    for c, cam in enumerate(cams):
        uv = cam.project(kp.positions.reshape(-1, 3)).reshape(T, len(KEYPOINTS), 2)
        views[c, ..., :2] = uv + rng.normal(0, noise_px, uv.shape)
        views[c, ..., 2] = 0.9
    return views


def _swap(views: np.ndarray, c: int, a: int, b: int) -> np.ndarray:
    out = views.copy()
    out[c, a:b] = views[c, a:b][:, mirror_indices()]
    return out


def test_clean_views_have_no_stretch_to_relabel() -> None:
    views = _pair_views()
    assert pair_relabelling(views, 0.3, FPS, 2203.0) == {}


def test_a_stretch_left_swapped_is_found_in_its_camera_and_turned_back() -> None:
    views = _pair_views()
    bad = _swap(_swap(views, 0, 30, 60), 1, 70, 80)
    found = pair_relabelling(bad, 0.3, FPS, 2203.0)
    assert found == {0: [(30, 60)], 1: [(70, 80)]}
    np.testing.assert_array_equal(relabelled(bad, found), views)


def test_a_one_frame_swap_is_too_short_to_matter() -> None:
    bad = _swap(_pair_views(), 1, 50, 51)
    assert label_jumps(np.where(bad[1, ..., 2:] > 0, bad[1, ..., :2], np.nan)).sum() == 2
    assert pair_relabelling(bad, 0.3, FPS, 2203.0) == {}


def test_the_minority_side_of_the_jumps_is_the_stretch() -> None:
    jumps = np.zeros(100, dtype=bool)
    jumps[[10]] = True  # labelled one way for 10 frames, the other for 90
    assert mirrored_stretches(jumps, 6) == [(0, 10)]
    jumps[[10, 40, 50]] = True
    assert mirrored_stretches(jumps, 6) == [(0, 10), (40, 50)]
