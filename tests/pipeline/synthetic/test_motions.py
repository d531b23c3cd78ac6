"""The motion library on its own: registry, determinism, smoothness and per-motion ranges
(degrees, before the motion is put on the floor; no OpenSim needed)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import MotionLibraryError
from pipeline.synthetic.motion_types import COORDINATES, TRANSLATIONS, Support
from pipeline.synthetic.motions import MOTIONS, generate_motion

IN_DISTRIBUTION = {"walk", "run", "squat", "sit_to_stand", "drop_jump"}
OUT_OF_DISTRIBUTION = {
    "sprint", "walk_circle", "change_direction", "supine", "prone", "roll_over", "arm_raise",
    "static",
}  # fmt: skip
SEEDS = range(4)


def col(name: str, seed: int, coord: str, duration_s: float | None = None) -> np.ndarray:
    return generate_motion(name, duration_s, 60.0, seed).coordinates.column(coord)


def test_registry_names_flags_and_durations():
    assert set(MOTIONS) == IN_DISTRIBUTION | OUT_OF_DISTRIBUTION
    for name, spec in MOTIONS.items():
        assert spec.name == name
        assert spec.in_distribution == (name in IN_DISTRIBUTION)
        assert 2.0 <= spec.default_duration_s <= 12.0


def test_unknown_motion_lists_the_valid_names():
    with pytest.raises(MotionLibraryError) as err:
        generate_motion("moonwalk")
    assert "moonwalk" in str(err.value)
    assert all(name in str(err.value) for name in MOTIONS)


@pytest.mark.parametrize(
    "kwargs", [{"seed": -1}, {"seed": 1.5}, {"duration_s": 0.0}, {"rate_hz": 0.0}]
)
def test_bad_arguments_raise(kwargs):
    with pytest.raises(MotionLibraryError):
        generate_motion("walk", **kwargs)


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_shape_names_determinism_and_smoothness(name):
    a = generate_motion(name, 2.0, 60.0, seed=7)
    b = generate_motion(name, 2.0, 60.0, seed=7)
    c = generate_motion(name, 2.0, 60.0, seed=8)
    assert a.coordinates.names == COORDINATES
    assert a.coordinates.values.shape == (121, len(COORDINATES))
    np.testing.assert_allclose(a.coordinates.times[[0, -1]], [0.0, 2.0])
    assert np.isfinite(a.coordinates.values).all()
    assert np.array_equal(a.coordinates.values, b.coordinates.values)
    assert not np.array_equal(a.coordinates.values, c.coordinates.values)
    assert a.foot_weight.shape == (121, 2) and a.heading_deg.shape == (121,)
    # Smooth curves, not noise: at 60 Hz no rotation moves > 20 deg a frame (1200 deg/s; a
    # drop landing reaches ~1000), and the curves' second differences are small next to their
    # first (white noise has a ratio of ~1.7; motion below 5 Hz stays under ~0.5).
    rot = a.coordinates.values[:, [i for i, n in enumerate(COORDINATES) if n not in TRANSLATIONS]]
    assert np.abs(np.diff(rot, axis=0)).max() < 20.0
    d1 = np.sqrt((np.diff(rot, axis=0) ** 2).mean(axis=0))
    d2 = np.sqrt((np.diff(rot, n=2, axis=0) ** 2).mean(axis=0))
    moving = d1 > 1e-3
    assert (d2[moving] / d1[moving]).max() < 0.6


def test_neutral_pose_defaults():
    values = generate_motion("static", 1.0, 60.0, 0).coordinates
    for side in "rl":
        assert 75 <= values.column(f"pro_sup_{side}").mean() <= 90  # thumbs forward
        assert -14.5 <= values.column(f"arm_add_{side}").mean() <= -7.5  # arms off the trunk
        assert values.column(f"wrist_flex_{side}").max() == 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_walk_ranges(seed):
    m = generate_motion("walk", None, 60.0, seed)
    knee, hip = m.coordinates.column("knee_angle_r"), m.coordinates.column("hip_flexion_r")
    assert 50 <= knee.max() <= 75
    assert knee.min() >= 0
    assert 35 <= np.ptp(hip) <= 60
    assert -25 <= m.coordinates.column("ankle_angle_r").min() <= -8
    assert m.contact.all()  # walking always has a foot down
    assert ((m.foot_weight > 0).all(axis=1)).any()  # with double support
    np.testing.assert_allclose(m.foot_weight.sum(axis=1), 1.0, atol=1e-9)
    # Arms swing against the legs: right shoulder flexes while the right hip extends.
    arm = m.coordinates.column("arm_flex_r")
    assert np.corrcoef(arm, hip)[0, 1] < -0.5


@pytest.mark.parametrize("seed", SEEDS)
def test_run_has_flight_and_deep_knee_flexion(seed):
    m = generate_motion("run", None, 60.0, seed)
    assert m.coordinates.column("knee_angle_r").max() > 80
    flight = 1.0 - m.contact.mean()
    assert 0.1 <= flight <= 0.4
    assert m.coordinates.column("elbow_flex_r").mean() > 65


@pytest.mark.parametrize("seed", SEEDS)
def test_squat_couples_hip_knee_ankle_and_trunk(seed):
    c = generate_motion("squat", None, 60.0, seed).coordinates
    knee = c.column("knee_angle_r")
    assert knee.max() > 80
    deep = knee > 0.8 * knee.max()
    assert c.column("hip_flexion_r")[deep].min() > 60
    assert c.column("ankle_angle_r")[deep].min() > 15
    assert c.column("pelvis_tilt")[deep].max() < -5  # leans forward
    assert np.corrcoef(knee, c.column("hip_flexion_l"))[0, 1] > 0.95


def test_sit_to_stand_starts_seated_and_stands_up():
    c = generate_motion("sit_to_stand", None, 60.0, 0).coordinates
    knee = c.column("knee_angle_r")
    assert knee[0] > 80 and knee.min() < 8 and knee[-1] > 80
    assert c.column("pelvis_tilt").min() < -15  # trunk flexion before seat-off


def test_drop_jump_lands_flexed_between_two_flights():
    m = generate_motion("drop_jump", None, 60.0, 0)
    edges = np.flatnonzero(np.diff(m.contact.astype(int)))
    assert len(edges) == 4  # step-off, landing, take-off, landing
    assert m.floor_m[0] > 0.2 and m.floor_m[-1] == 0.0
    knee = m.coordinates.column("knee_angle_r")
    assert knee[edges[1] : edges[2]].max() > 60


def test_walk_circle_turns_continuously():
    heading = generate_motion("walk_circle", None, 60.0, 1).heading_deg
    turn = np.diff(heading)
    assert (np.sign(turn) == np.sign(turn[0])).all()
    assert abs(heading[-1] - heading[0]) > 90


@pytest.mark.parametrize("seed", SEEDS)
def test_change_direction_cuts_about_90_degrees(seed):
    heading = generate_motion("change_direction", None, 60.0, seed).heading_deg
    assert 80 <= abs(heading[-1] - heading[0]) <= 100
    assert np.ptp(heading[:60]) < 1.0  # straight walking first


@pytest.mark.parametrize("name, tilt", [("supine", 90.0), ("prone", -90.0)])
def test_lying_pelvis_is_horizontal_and_limbs_move(name, tilt):
    m = generate_motion(name, None, 60.0, 2)
    assert m.spec.support is Support.BODY
    assert np.abs(m.coordinates.column("pelvis_tilt") - tilt).max() < 12
    moving = [n for n in COORDINATES if np.ptp(m.coordinates.column(n)) > 20]
    assert len(moving) >= 2


def test_roll_over_rolls_half_a_turn_about_the_long_axis():
    c = generate_motion("roll_over", None, 60.0, 3).coordinates
    rot = c.column("pelvis_rotation")
    assert abs(rot[0]) < 5 and 175 <= abs(rot[-1]) <= 185
    assert np.abs(c.column("pelvis_tilt") - 90).max() < 5
    assert np.ptp(c.column("pelvis_tz")) > 0.2  # rolls sideways


def test_arm_raise_goes_overhead_or_out():
    c = generate_motion("arm_raise", None, 60.0, 0).coordinates
    for side in "rl":
        assert c.column(f"arm_flex_{side}").max() > 110 or c.column(f"arm_add_{side}").min() < -75
    assert np.ptp(c.column("knee_angle_r")) == 0.0  # legs stay put


def test_static_only_sways():
    c = generate_motion("static", None, 60.0, 5).coordinates
    rot = c.values[:, [i for i, n in enumerate(COORDINATES) if n not in TRANSLATIONS]]
    assert np.ptp(rot, axis=0).max() < 1.5
