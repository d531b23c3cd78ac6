"""OpenSim inverse kinematics (pipeline.opensim.ik) recovers known coordinates of the
uniformly scaled truth subject (tests/pipeline/opensim/uniform_subject.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import InverseKinematicsError
from pipeline.io.mot import read_mot
from pipeline.markers import KEYPOINTS, ROTATIONAL_DOFS, TRANSLATIONAL_DOFS
from pipeline.opensim.ik import run_ik
from pipeline.opensim.scaling import scale_model
from pipeline.stage_configs import IKConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories
from tests.pipeline.opensim.uniform_subject import (
    GAIT,
    TRANSLATIONS,
    C,
    S,
    assert_recovered,
    motion,
    render,
)


def test_ik_recovers_a_gait_like_motion(
    truth_model: osim.Model, scaled: dict, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    truth = motion(**GAIT)
    res = run_ik(scaled["lstm"].model_path, render(truth_model, truth), tmp_path, name="gait")
    assert capfd.readouterr().out == ""  # OpenSim kept off stdout
    errors = assert_recovered(res.coordinates, truth)
    assert max(errors[n] for n in TRANSLATIONS) < 1e-3
    assert res.coordinates.values.shape == (30, 40)
    assert res.marker_rms_m.shape == (30,) and res.marker_rms_m.max() < 1e-3
    assert (res.marker_max_m >= res.marker_rms_m).all()
    assert res.skipped_frames == () and res.dropped == ()
    assert set(res.unobserved) == {
        *(f"neck_{a}" for a in ("flexion", "bending", "rotation")),
        *(f"{c}_{side}" for c in ("mtp_angle", "wrist_flex", "wrist_dev") for side in "rl"),
    }
    on_disk = read_mot(res.mot_path)
    assert on_disk.names == res.coordinates.names
    np.testing.assert_allclose(on_disk.values, res.coordinates.values, atol=1e-6)
    errs = np.loadtxt(res.marker_errors_path, skiprows=7)
    np.testing.assert_allclose(errs[:, 1], res.marker_rms_m, atol=1e-8)
    assert (errs[:, 3] == 43).all()  # every marker task of the withoutHands setup
    assert "Running tool gait" in res.log_path.read_text()
    assert not list(tmp_path.glob("*tmp*")) and not list(tmp_path.glob("*locations*"))


def test_ik_recovers_moving_arms_at_tight_accuracy(
    truth_model: osim.Model, scaled: dict, tmp_path: Path
) -> None:
    truth = motion(
        **GAIT,
        arm_flex_r=20 * S,
        arm_add_r=-60 + 10 * C,
        arm_rot_r=10 * S,
        arm_flex_l=-15 * S,
        arm_add_l=-50 + 0 * S,
        elbow_flex_l=40 + 0 * S,
        pro_sup_l=70 + 10 * S,
    )
    cfg = IKConfig(accuracy=1e-7)
    res = run_ik(scaled["lstm"].model_path, render(truth_model, truth), tmp_path, config=cfg)
    assert_recovered(res.coordinates, truth)


@pytest.mark.parametrize(
    "pose",
    [
        pytest.param({"pelvis_tilt": -90 + 3 * S, "pelvis_rotation": 10 * S}, id="supine"),
        pytest.param(
            {"pelvis_tilt": -90 + 0 * S, "pelvis_rotation": np.linspace(0, 150, 30)},
            id="rolling-past-90",
        ),
        pytest.param({"pelvis_rotation": 170 + 10 * S}, id="facing-back"),
    ],
)
def test_ik_recovers_poses_beyond_the_model_ranges(
    truth_model: osim.Model, scaled: dict, tmp_path: Path, pose: dict
) -> None:
    truth = motion(**{**GAIT, "pelvis_ty": 0.15 + 0 * S, **pose})
    res = run_ik(scaled["lstm"].model_path, render(truth_model, truth), tmp_path)
    assert_recovered(res.coordinates, truth)


def test_ik_with_body25_keypoints(truth_model: osim.Model, scaled: dict, tmp_path: Path) -> None:
    truth = motion(**GAIT)
    keypoints = render(truth_model, truth).select(KEYPOINTS)
    res = run_ik(scaled["body25"].model_path, keypoints, tmp_path, markerset="body25")
    assert res.dropped == ("marker Nose",)
    assert res.marker_rms_m.max() < 2e-3
    legs = tuple(n for n in GAIT if "elbow" not in n)
    assert_recovered(res.coordinates, motion(**{n: GAIT[n] for n in legs}), rot_deg=2.0)


def test_ik_handles_missing_markers(truth_model: osim.Model, scaled: dict, tmp_path: Path) -> None:
    truth = motion(**GAIT)
    trial = render(truth_model, truth)
    pos = trial.positions.copy()
    pos[5:12, trial.names.index("r_knee_study")] = np.nan
    pos[12] = np.nan  # a frame where nothing was seen
    trial = MarkerTrajectories(trial.names, pos, trial.rate_hz, trial.times)
    trial = trial.select([n for n in trial.names if n != "r_thigh1_study"])
    res = run_ik(scaled["lstm"].model_path, trial, tmp_path)
    assert res.dropped == ("marker r_thigh1_study",)
    assert res.skipped_frames == (12,)
    keep = np.r_[0:12, 13:30]
    np.testing.assert_allclose(res.coordinates.times, truth.times[keep], atol=1e-6)
    kept = Coordinates(truth.names, truth.values[keep], truth.times[keep])
    assert_recovered(res.coordinates, kept)
    errs = np.loadtxt(res.marker_errors_path, skiprows=7)
    assert (errs[5:12, 3] == 41).all() and errs[0, 3] == 42


def test_ik_refuses_an_empty_trial(truth_model: osim.Model, scaled: dict, tmp_path: Path) -> None:
    trial = render(truth_model, motion(**GAIT))
    empty = MarkerTrajectories(trial.names, trial.positions * np.nan, trial.rate_hz, trial.times)
    with pytest.raises(InverseKinematicsError, match="every sample is NaN"):
        run_ik(scaled["lstm"].model_path, empty, tmp_path)


def test_ik_refuses_the_wrong_marker_set(
    truth_model: osim.Model, scaled: dict, tmp_path: Path
) -> None:
    keypoints = render(truth_model, motion(**GAIT)).select(KEYPOINTS)
    with pytest.raises(InverseKinematicsError, match="none of the 'lstm' IK markers"):
        run_ik(scaled["lstm"].model_path, keypoints, tmp_path)


def test_scaling_and_ik_on_a_synthetic_subject(tmp_path: Path) -> None:
    """A pipeline.synthetic.subjects subject: arms down in the static trial, Body25 keypoints."""
    synthetic = pytest.importorskip("pipeline.synthetic.trials")
    static = synthetic.synthesize_trial("static", 3, duration_s=1.5, rate_hz=30.0)
    subject = static.subject
    res = scale_model(
        static.markers.merged(static.keypoints_clean), subject.height_m, subject.mass_kg, tmp_path
    )
    for body, factors in res.scale_factors.items():
        assert factors == pytest.approx((subject.scale,) * 3, rel=0.01), body
    scored = ROTATIONAL_DOFS + TRANSLATIONAL_DOFS
    for name in ("walk", "roll_over"):
        trial = synthetic.synthesize_trial(name, 3, duration_s=0.5)
        markers = trial.markers.merged(trial.keypoints_clean)
        ik = run_ik(res.model_path, markers, tmp_path, name=name)
        truth = trial.coordinates
        idx = [truth.names.index(n) for n in scored]
        assert_recovered(
            ik.coordinates, Coordinates(scored, truth.values[:, idx], truth.times), 1.0
        )
