import numpy as np
import pytest

from pipeline.camera import cameras_from_dict, cameras_to_dict
from pipeline.errors import CalibrationError
from pipeline.synthetic.rig import RigSpec, trial_offsets, virtual_rig
from pipeline.synthetic.trials import synthesize_trial

SEEDS = [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("seed", SEEDS)
def test_geometry_is_an_opencap_rig(seed: int) -> None:
    rig = virtual_rig(seed)
    assert isinstance(rig, RigSpec) and rig.names == ("cam0", "cam1") and rig.fps == 60.0
    azimuths = []
    for cam in rig.cameras:
        c = cam.centre_m
        azimuths.append(np.degrees(np.arctan2(c[2], c[0])))
        assert 3.0 <= np.hypot(c[0], c[2]) <= 4.0
        assert 1.0 <= c[1] <= 1.5
        # The optical axis passes near the vertical through the origin, at pelvis height.
        axis = cam.R[2]
        s = -(c[0] * axis[0] + c[2] * axis[2]) / (axis[0] ** 2 + axis[2] ** 2)
        aim = c + s * axis
        assert np.hypot(aim[0], aim[2]) < 0.15 and 0.7 <= aim[1] <= 1.0
        w, h = cam.image_size
        assert (w, h) == (1280, 720)
        assert 0.75 <= cam.K[0, 0] / w <= 1.2 and cam.K[0, 0] == cam.K[1, 1]
        assert abs(cam.K[0, 2] - w / 2) < 0.02 * w and abs(cam.K[1, 2] - h / 2) < 0.02 * h
        k1, k2, p1, p2, k3 = cam.dist
        assert abs(k1) <= 0.1 and abs(k2) <= 0.03 and max(abs(p1), abs(p2)) <= 1e-3
    assert azimuths[0] == pytest.approx(45, abs=5) and azimuths[1] == pytest.approx(-45, abs=5)


@pytest.mark.parametrize("seed", SEEDS[:4])
def test_a_walk_through_the_centre_stays_in_both_images(seed: int) -> None:
    walk = synthesize_trial("walk", seed, duration_s=1.5)
    assert np.ptp(walk.keypoints_clean.positions[..., 0]) > 2.0  # metres of travel
    for cam in virtual_rig(seed, resolution=(320, 180)).cameras:
        uv = cam.project(walk.keypoints_clean.positions.reshape(-1, 3))
        w, h = cam.image_size
        assert np.all((uv > 3) & (uv < np.array([w, h]) - 4)), cam.name


def test_deterministic_and_resolution_only_scales_pixels() -> None:
    a, b = virtual_rig(7), virtual_rig(7)
    assert cameras_to_dict(a.cameras) == cameras_to_dict(b.cameras)
    assert a.offsets_frames == b.offsets_frames
    assert cameras_to_dict(virtual_rig(8).cameras) != cameras_to_dict(a.cameras)
    hd = virtual_rig(7, resolution=(1920, 1080))
    for lo, hi in zip(a.cameras, hd.cameras, strict=True):
        np.testing.assert_allclose(hi.R, lo.R)
        np.testing.assert_allclose(hi.t, lo.t)
        np.testing.assert_allclose(hi.K[:2] / 1.5, lo.K[:2], rtol=1e-3, atol=0.5)
    round_trip = cameras_from_dict(cameras_to_dict(a.cameras))
    assert [c.name for c in round_trip] == ["cam0", "cam1"]


@pytest.mark.parametrize("seed", SEEDS)
def test_offsets_follow_the_sync_convention(seed: int) -> None:
    rig = virtual_rig(seed, n_cameras=3)
    assert rig.offsets_frames[0] == 0
    assert all(2 <= abs(o) <= 6 for o in rig.offsets_frames[1:])
    assert rig.offsets_by_name()["cam0"] == 0
    per_trial = trial_offsets(seed, "walk", 3)
    assert per_trial == trial_offsets(seed, "walk", 3) and per_trial[0] == 0
    assert all(2 <= abs(o) <= 6 for o in per_trial[1:])


def test_offsets_differ_between_trials() -> None:
    names = ["static", "walk", "squat", "run", "sit_to_stand", "drop_jump"]
    assert len({trial_offsets(0, n)[1] for n in names}) > 1


def test_three_cameras_spread_over_the_front() -> None:
    rig = virtual_rig(0, n_cameras=3)
    az = [np.degrees(np.arctan2(c.centre_m[2], c.centre_m[0])) for c in rig.cameras]
    np.testing.assert_allclose(az, [45, 0, -45], atol=5)


@pytest.mark.parametrize(
    "kwargs", [{"seed": -1}, {"seed": 0, "n_cameras": 1}, {"seed": 0, "resolution": (8, 8)}]
)
def test_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(CalibrationError):
        virtual_rig(**kwargs)
