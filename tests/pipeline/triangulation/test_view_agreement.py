"""Views that disagree: miscalibrated cameras, biased detectors and left/right swaps."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.markers import KEYPOINTS
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.triangulation.dlt import triangulate
from pipeline.triangulation.left_right import fix_left_right, mirror_indices
from pipeline.triangulation.view_agreement import triangulate_trial

FPS = 60.0
MIRROR = mirror_indices()


@pytest.fixture(scope="module")
def walk() -> np.ndarray:
    """``(120, 20, 3)`` true keypoints of a 2 s walk."""
    return synthesize_trial("walk", 5, duration_s=2.0).keypoints_clean.positions


def observe(truth, cameras, noise_px=1.0, seed=0) -> np.ndarray:
    """``(C, T, 20, 3)`` projections with noise and confidences."""
    rng = np.random.default_rng(seed)
    T = len(truth)
    out = []
    for cam in cameras:
        uv = cam.project(truth.reshape(-1, 3)).reshape(T, -1, 2)
        uv += rng.normal(0.0, noise_px, uv.shape)
        conf = rng.uniform(0.6, 1.0, uv.shape[:2])
        out.append(np.concatenate([uv, conf[..., None]], axis=2))
    return np.stack(out)


def rotated(cam, degrees: float):
    """The real camera, panned by ``degrees`` about its centre from its calibration."""
    turn = Rotation.from_euler("y", degrees, degrees=True).as_matrix()
    return cam.with_extrinsics(turn @ cam.R, turn @ cam.t)


def test_a_miscalibrated_camera_is_named_and_no_frame_is_lost(walk) -> None:
    cams = list(virtual_rig(5, 4).cameras)
    real = cams.copy()
    real[2] = rotated(cams[2], 3.0)  # the recording's camera 2 is 3 deg off its calibration
    kp = observe(walk, real)
    res = triangulate_trial(kp, cams, FPS, 0.2, 15.0)
    assert len(res.report["warnings"]) == 1
    assert res.report["warnings"][0].startswith("camera cam2 reprojects")
    assert "check its calibration" in res.report["warnings"][0]
    assert res.report["per_camera"]["cam2"]["ratio_to_others"] > 2.0
    assert np.isfinite(res.points).all()
    err = np.linalg.norm(res.points - walk, axis=-1)
    assert np.median(err) < 0.03  # the other three views carry it
    for pair in ([0, 2], [2, 3]):  # the bad camera in a pair: degraded, never dropped
        two = triangulate_trial(kp[pair], [cams[i] for i in pair], FPS, 0.2, 15.0)
        assert np.isfinite(two.points).all()
        assert two.report["warnings"] == []  # two views cannot say which one is off


def test_a_15_px_detector_bias_degrades_without_dropping(walk) -> None:
    cams = list(virtual_rig(5, 2).cameras)
    kp = observe(walk, cams, noise_px=4.0)
    kp[1, ..., 0] += 15.0  # camera 1's detector puts every keypoint 15 px to the right
    res = triangulate_trial(kp, cams, FPS, 0.2, 15.0)
    assert np.isfinite(res.points).all()
    assert res.report["threshold_px"] >= 15.0
    old = triangulate(kp[..., :2], kp[..., 2], cams, 0.2, 15.0)
    assert np.isnan(old.points).any()  # a fixed 15 px threshold loses points
    err = np.linalg.norm(res.points - walk, axis=-1)
    assert np.median(err) < 0.08  # 15 px at 4 m is ~6 cm, which two views cannot undo


def _swap(kp: np.ndarray, cam: int, a: int, b: int) -> None:
    kp[cam, a:b] = kp[cam, a:b][:, MIRROR]


def test_left_right_swaps_are_found_per_camera_with_four_views(walk) -> None:
    cams = list(virtual_rig(5, 4).cameras)
    kp = observe(walk, cams)
    _swap(kp, 1, 20, 45)
    _swap(kp, 3, 70, 76)
    fixed, swapped = fix_left_right(kp, cams, 0.2)
    truth = np.zeros_like(swapped)
    truth[1, 20:45] = truth[3, 70:76] = True
    assert (swapped != truth).sum() <= 2  # a frame where both sides overlap may stay unclear
    res = triangulate_trial(kp, cams, FPS, 0.2, 15.0)
    swaps = res.report["left_right_swaps"]
    assert swaps["cam1"]["frames"] >= 24 and swaps["cam3"]["frames"] >= 5
    assert swaps["cam0"]["frames"] == swaps["cam2"]["frames"] == 0
    err = np.linalg.norm(res.points - walk, axis=-1)
    assert np.percentile(err, 99) < 0.03


def test_a_swap_in_one_of_two_views_is_put_on_the_right_camera(walk) -> None:
    cams = list(virtual_rig(5, 2).cameras)
    kp = observe(walk, cams)
    _swap(kp, 1, 30, 60)
    _, swapped = fix_left_right(kp, cams, 0.2)
    assert not swapped[0].any()
    assert abs(int(swapped[1, 30:60].sum()) - 30) <= 2 and not swapped[1, :28].any()
    names = [KEYPOINTS[i] for i in range(20) if MIRROR[i] != i]
    assert len(names) == 18


def test_no_swap_on_clean_views(walk) -> None:
    cams = list(virtual_rig(5, 3).cameras)
    _, swapped = fix_left_right(observe(walk, cams, noise_px=3.0), cams, 0.2)
    assert not swapped.any()


@pytest.mark.parametrize(("n_cams", "pair"), [(2, (0, 1)), (4, (1, 3))])
def test_two_cameras_given_each_others_keypoints_are_named(walk, n_cams, pair) -> None:
    """Two cameras' names swapped (in the calibration, or their files): a `done` run with a
    high reprojection error and, now, a warning naming both."""
    cams = list(virtual_rig(5, n_cams).cameras)
    kp = observe(walk, cams)
    res = triangulate_trial(kp, cams, FPS, 0.2, 15.0)
    assert res.report["swapped_cameras"] is None
    assert not any("swapped" in w for w in res.report["warnings"])
    i, j = pair
    order = list(range(n_cams))
    order[i], order[j] = j, i
    swapped = triangulate_trial(kp[order], cams, FPS, 0.2, 15.0)
    found = swapped.report["swapped_cameras"]
    assert found is not None and sorted(found["cameras"]) == [f"cam{i}", f"cam{j}"]
    assert found["swapped_px"] * 3 < found["as_named_px"]
    assert swapped.report["reprojection_px"]["mean"] > 3 * res.report["reprojection_px"]["mean"]
    words = [w for w in swapped.report["warnings"] if "look swapped" in w]
    assert len(words) == 1 and f"cam{i}" in words[0] and f"cam{j}" in words[0]


def test_a_miscalibrated_camera_is_not_called_swapped(walk) -> None:
    cams = list(virtual_rig(5, 4).cameras)
    real = cams.copy()
    real[2] = rotated(cams[2], 3.0)
    res = triangulate_trial(observe(walk, real), cams, FPS, 0.2, 15.0)
    assert res.report["swapped_cameras"] is None
