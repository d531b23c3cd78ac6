"""Synthetic trials on the real OpenSim model: determinism, noise, keypoint and marker
geometry, ground contact, and the files a trial is written to."""

from __future__ import annotations

import json

import numpy as np
import opensim
import pytest

from pipeline.errors import MotionLibraryError
from pipeline.io.mot import read_mot
from pipeline.io.trc import read_trc
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT
from pipeline.synthetic.motion_types import COORDINATES, EXCEEDS_MODEL_RANGE
from pipeline.synthetic.motions import MOTIONS, generate_motion
from pipeline.synthetic.subjects import KEYPOINT_MARKERS, generic_model
from pipeline.synthetic.trials import render_markers, synthesize_trial, write_trial

pytestmark = pytest.mark.integration
SEED = 11


@pytest.fixture(scope="module")
def static():
    return synthesize_trial("static", SEED, duration_s=1.0)


@pytest.fixture(scope="module")
def walk():
    return synthesize_trial("walk", SEED, noise_mm=18.0, duration_s=3.0)


def test_same_arguments_give_bitwise_identical_trials(walk):
    again = synthesize_trial("walk", SEED, noise_mm=18.0, duration_s=3.0)
    assert again.subject == walk.subject
    for a, b in [(again.keypoints, walk.keypoints), (again.markers, walk.markers)]:
        assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(again.coordinates.values, walk.coordinates.values)


def test_static_and_motion_share_the_subject_and_seeds_differ(static, walk):
    assert static.subject == walk.subject
    other = synthesize_trial("static", SEED + 1, duration_s=1.0)
    assert other.subject != static.subject
    assert not np.allclose(other.markers.positions, static.markers.positions)


def test_shapes_and_names(walk):
    n = walk.coordinates.values.shape[0]
    assert n == 181
    assert walk.keypoints.names == KEYPOINTS and walk.keypoints_clean.names == KEYPOINTS
    assert walk.markers.names == ANATOMICAL_MARKERS
    assert walk.coordinates.names == COORDINATES
    for traj in (walk.keypoints, walk.keypoints_clean, walk.markers):
        assert traj.positions.shape[0] == n and traj.rate_hz == 60.0
        np.testing.assert_allclose(traj.times, walk.coordinates.times)
        assert np.isfinite(traj.positions).all()


def test_noise_has_the_requested_std_and_midhip_follows_the_hips(walk):
    idx = [KEYPOINTS.index(k) for k in KEYPOINT_MARKERS]
    err = (walk.keypoints.positions - walk.keypoints_clean.positions)[:, idx] * 1e3
    assert err.std() == pytest.approx(18.0, rel=0.10)
    assert abs(err.mean()) < 1.0
    for traj in (walk.keypoints, walk.keypoints_clean):
        mid = 0.5 * (traj.marker("RHip") + traj.marker("LHip"))
        np.testing.assert_allclose(traj.marker(ROOT), mid, atol=1e-12)


def test_zero_noise_keypoints_are_the_clean_ones(static):
    assert np.array_equal(static.keypoints.positions, static.keypoints_clean.positions)
    with pytest.raises(MotionLibraryError):
        synthesize_trial("static", SEED, noise_mm=-1.0)
    with pytest.raises(MotionLibraryError, match="walk"):
        synthesize_trial("moonwalk", SEED)


def test_static_keypoints_are_anatomically_ordered(static):
    k = static.keypoints_clean
    for side in "RL":
        hip, knee, ankle = (k.marker(side + j)[:, 1] for j in ("Hip", "Knee", "Ankle"))
        assert (hip > knee).all() and (knee > ankle).all()
        assert (k.marker(side + "Shoulder")[:, 1] > k.marker(side + "Elbow")[:, 1]).all()
        assert (k.marker(side + "Elbow")[:, 1] > k.marker(side + "Wrist")[:, 1]).all()
        assert 0.01 < k.marker(side + "Heel")[:, 1].min() < 0.08  # heels near the floor
        assert 0.0 < k.marker(side + "BigToe")[:, 1].min() < 0.05
    # Right is +Z for a subject facing +X (heading within +-10 deg).
    assert (k.marker("RHip")[:, 2] > k.marker("LHip")[:, 2] + 0.1).all()
    assert (k.marker("RShoulder")[:, 2] > k.marker("LShoulder")[:, 2] + 0.2).all()
    # Arms slightly abducted: wrists clear of the hips.
    assert (k.marker("RWrist")[:, 2] - k.marker("RHip")[:, 2] > 0.05).all()
    height = static.subject.height_m
    assert 0.78 * height < k.marker("Neck")[:, 1].mean() < 0.88 * height
    assert np.ptp(k.positions, axis=0).max() < 0.01  # only tiny sway


def test_markers_on_one_body_keep_their_distances(walk):
    m, k = walk.markers, walk.keypoints_clean
    pairs = [
        (m.marker("r_knee_study"), m.marker("r_mknee_study")),
        (m.marker("L_ankle_study"), m.marker("L_mankle_study")),
        (m.marker("r.ASIS_study"), m.marker("L.PSIS_study")),
        (m.marker("r_lwrist_study"), m.marker("r_mwrist_study")),
        (m.marker("r_thigh1_study"), k.marker("RKnee")),
        (m.marker("C7_study"), k.marker("LShoulder")),
    ]
    for a, b in pairs:
        d = np.linalg.norm(a - b, axis=1)
        assert np.ptp(d) < 1e-6


def test_walk_is_on_the_floor_and_moves_forward(walk):
    c, k = walk.coordinates, walk.keypoints_clean
    plan = generate_motion("walk", 3.0, 60.0, SEED)
    tx, tz = c.column("pelvis_tx"), c.column("pelvis_tz")
    assert 0.9 < np.hypot(tx[-1] - tx[0], tz[-1] - tz[0]) / 3.0 < 1.7
    assert 0.02 < np.ptp(c.column("pelvis_ty")) < 0.09
    for col, side in enumerate("RL"):
        single = (plan.foot_weight[1:, col] > 0.999) & (plan.foot_weight[:-1, col] > 0.999)
        toe = k.marker(side + "BigToe")
        assert np.linalg.norm(np.diff(toe[:, [0, 2]], axis=0), axis=1)[single].max() < 0.006
        assert toe[1:][single, 1].max() < 0.06  # the stance toe stays down
    feet = np.stack([k.marker(n)[:, 1] for n in ("RHeel", "LHeel", "RBigToe", "LBigToe")])
    assert feet.min() > -0.01 and np.sort(feet.min(axis=0))[-1] < 0.06


def test_run_flies_and_drop_jump_starts_on_the_box():
    run = synthesize_trial("run", 3, duration_s=1.5)
    plan = generate_motion("run", 1.5, 60.0, 3)
    toes = np.minimum(run.keypoints_clean.marker("RBigToe")[:, 1],
                      run.keypoints_clean.marker("LBigToe")[:, 1])  # fmt: skip
    assert toes[~plan.contact].max() > 0.04
    jump = synthesize_trial("drop_jump", 3)
    box = generate_motion("drop_jump", None, 60.0, 3).floor_m[0] * jump.subject.scale
    heel = jump.keypoints_clean.marker("RHeel")[:, 1]
    assert heel[0] == pytest.approx(box + heel[-1], abs=0.01)
    assert jump.coordinates.column("pelvis_ty").max() > jump.coordinates.column("pelvis_ty")[-1]


@pytest.mark.parametrize("name", ["supine", "prone", "roll_over"])
def test_lying_bodies_rest_on_the_floor(name):
    trial = synthesize_trial(name, 4, duration_s=4.0)
    k = trial.keypoints_clean
    trunk = k.marker("Neck") - k.marker(ROOT)
    elevation = np.degrees(np.arctan2(trunk[:, 1], np.hypot(trunk[:, 0], trunk[:, 2])))
    assert np.abs(elevation[[0, -1]]).max() < 15  # flat at rest (start and end)
    assert k.marker(ROOT)[:, 1].max() < 0.40
    lowest = np.minimum(trial.markers.positions[:, :, 1].min(axis=1), k.positions[:, :, 1].min(1))
    assert lowest.min() > -0.005 and lowest.max() < 0.08


@pytest.mark.parametrize("name", sorted(MOTIONS))
def test_every_motion_renders_within_its_documented_ranges(name):
    trial = synthesize_trial(name, 2, duration_s=1.5)
    assert np.isfinite(trial.markers.positions).all()
    assert trial.markers.positions[:, :, 1].min() > -0.03
    model = generic_model()
    coords = model.getCoordinateSet()
    for j, cname in enumerate(trial.coordinates.names):
        coord = coords.get(cname)
        v = trial.coordinates.values[:, j]
        if coord.getMotionType() == opensim.Coordinate.Rotational:
            v = np.deg2rad(v)
        inside = (v >= coord.getRangeMin() - 1e-6).all() and (v <= coord.getRangeMax() + 1e-6).all()
        assert inside or cname in EXCEEDS_MODEL_RANGE, cname


def test_render_markers_reproduces_the_trial(walk):
    again = render_markers(walk.subject, walk.coordinates, walk.markers.rate_hz)
    np.testing.assert_allclose(again.select(ANATOMICAL_MARKERS).positions,
                               walk.markers.positions, atol=1e-9)  # fmt: skip
    np.testing.assert_allclose(again.select(KEYPOINTS).positions,
                               walk.keypoints_clean.positions, atol=1e-9)  # fmt: skip


def test_write_trial_round_trips(tmp_path, walk):
    paths = write_trial(walk, tmp_path / "trial")
    assert {p.name for p in paths.values()} == {
        "keypoints.trc", "markers.trc", "truth.mot", "subject.json"}  # fmt: skip
    kp = read_trc(paths["keypoints"])
    assert kp.names == KEYPOINTS
    np.testing.assert_allclose(kp.positions, walk.keypoints.positions, atol=1e-6)
    mk = read_trc(paths["markers"])
    np.testing.assert_allclose(mk.positions, walk.markers.positions, atol=1e-6)
    truth = read_mot(paths["truth"])
    assert truth.names == COORDINATES
    np.testing.assert_allclose(truth.values, walk.coordinates.values, atol=1e-6)
    meta = json.loads(paths["subject"].read_text())
    assert meta["seed"] == SEED and meta["motion"] == "walk" and meta["noise_mm"] == 18.0
    assert meta["height_m"] == walk.subject.height_m and meta["mass_kg"] == walk.subject.mass_kg
    assert meta["scale"] == walk.subject.scale and meta["rate_hz"] == 60.0
