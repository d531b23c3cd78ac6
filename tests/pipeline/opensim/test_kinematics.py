"""OpenSim scaling and IK against a ground truth built here: the generic model with the LSTM
and Body25 markers, scaled uniformly by 1.08, posed at known coordinates (real OpenSim)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import InverseKinematicsError, MarkerSetError, ScalingError, SubjectError
from pipeline.io.mot import read_mot
from pipeline.markers import (
    ANATOMICAL_MARKERS,
    KEYPOINTS,
    ROOT,
    ROTATIONAL_DOFS,
    TRANSLATIONAL_DOFS,
)
from pipeline.opensim.kinematics import ScalingResult, check_scale_factors, run_ik, scale_model
from pipeline.opensim.setup import (
    add_markers,
    load_model,
    marker_positions,
    markerset_files,
    scale_uniformly,
)
from pipeline.stage_configs import IKConfig, ScalingConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories

SCALE = 1.08
HEIGHT_M = 1.70 * SCALE
RATE_HZ = 60.0
TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


@pytest.fixture(scope="module")
def truth_model() -> osim.Model:
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    model = add_markers(load_model(lstm.model), lstm.markers, body25.markers)
    return scale_uniformly(model, SCALE)


def render(model: osim.Model, coords: Coordinates, rate_hz: float = RATE_HZ) -> MarkerTrajectories:
    """The 43 anatomical markers and the 20 keypoints (midHip = Body25's CHip) at ``coords``."""
    names = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)
    traj = marker_positions(model, coords, names, rate_hz)
    return MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, traj.positions, rate_hz, traj.times)


def motion(n_frames: int = 30, **curves: np.ndarray) -> Coordinates:
    """Coordinates over ``n_frames`` at 60 Hz; ``curves`` are functions of s = sin(2 pi t/0.5)."""
    names = tuple(curves)
    return Coordinates(names, np.stack([curves[n] for n in names], axis=1), _t(n_frames))


def _t(n: int) -> np.ndarray:
    return np.arange(n) / RATE_HZ


S = np.sin(2 * np.pi * _t(30) / 0.5)
C = np.cos(2 * np.pi * _t(30) / 0.5)
GAIT = {
    "pelvis_tilt": 5 * S,
    "pelvis_list": 3 * C,
    "pelvis_rotation": 20 * S,
    "pelvis_tx": 0.6 * _t(30),
    "pelvis_ty": 1.0 + 0.02 * S,
    "pelvis_tz": 0.05 * S,
    "hip_flexion_r": 30 + 20 * S,
    "hip_adduction_r": 5 * C,
    "hip_rotation_r": 8 * S,
    "knee_angle_r": 40 + 30 * S,
    "ankle_angle_r": 10 * S,
    "subtalar_angle_r": 5 * C,
    "hip_flexion_l": 10 - 15 * S,
    "hip_adduction_l": 0 * S,
    "hip_rotation_l": -6 * C,
    "knee_angle_l": 20 + 10 * C,
    "ankle_angle_l": -8 * S,
    "subtalar_angle_l": 0 * S,
    "L5_S1_Flex_Ext": -8 * S,
    "L5_S1_Lat_Bending": 5 * S,
    "L5_S1_axial_rotation": 8 * C,
    "elbow_flex_r": 30 + 20 * S,
}


def assert_recovered(
    result: Coordinates, truth: Coordinates, rot_deg: float = 0.5, trans_mm: float = 2.0
) -> dict[str, float]:
    """Max |error| per truth coordinate (deg or m), asserting the tolerances."""
    errors = {}
    for n in truth.names:
        diff = result.column(n) - truth.column(n)
        if n not in TRANSLATIONS:  # an angle and the same angle +-360 deg are one pose
            diff = (diff + 180.0) % 360.0 - 180.0
        errors[n] = float(np.abs(diff).max())
    limit = {n: trans_mm * 1e-3 if n in TRANSLATIONS else rot_deg for n in truth.names}
    bad = {n: round(e, 4) for n, e in errors.items() if e > limit[n]}
    assert not bad, f"coordinates off (deg or m): {bad}"
    return errors


@pytest.fixture(scope="module")
def static(truth_model: osim.Model) -> MarkerTrajectories:
    """1.3 s standing still in the default pose, at 30 Hz."""
    still = Coordinates(("pelvis_ty",), np.full((40, 1), 0.94 * SCALE), np.arange(40) / 30.0)
    return render(truth_model, still, 30.0)


@pytest.fixture(scope="module")
def scaled(static: MarkerTrajectories, tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("scaled")
    return {ms: scale_model(static, HEIGHT_M, 70.0, out, markerset=ms) for ms in ("lstm", "body25")}


# --- scaling ---------------------------------------------------------------------------


def test_scaling_recovers_a_uniform_factor(scaled: dict) -> None:
    res: ScalingResult = scaled["lstm"]
    assert res.model_path.is_file() and res.model_path.name == "scaled_lstm.osim"
    assert len(res.scale_factors) == 22
    for body, factors in res.scale_factors.items():
        assert factors == pytest.approx((SCALE,) * 3, rel=0.01), body
    assert res.implied_height_m == pytest.approx(HEIGHT_M, rel=0.01)
    assert res.marker_rms_m is not None and res.marker_rms_m < 1e-4
    assert res.dropped == ()
    assert res.static_window is not None and res.static_window.duration_s == pytest.approx(1.0)
    assert "overall scale factor" in res.log_path.read_text()
    model = osim.Model(str(res.model_path))
    assert sum(b.getMass() for b in model.getBodySet()) == pytest.approx(70.0)
    assert not list(res.model_path.parent.glob("*.tmp*"))


def test_scaling_with_the_body25_keypoints(scaled: dict) -> None:
    res: ScalingResult = scaled["body25"]
    assert res.dropped == ("marker Nose",)  # a marker-placer task; Body25 has no Nose keypoint
    for body, factors in res.scale_factors.items():
        # the setup's head measurement (Head-Nose) is off, so the head keeps its size
        expected = 1.0 if body == "head" else SCALE
        assert factors == pytest.approx((expected,) * 3, rel=0.01), body


def test_scaling_an_arms_down_static_pose(truth_model: osim.Model, tmp_path: Path) -> None:
    """Pairs across the shoulder and elbow are measured on the generic model posed like the
    subject (its default pose has the arms out in a T)."""
    names = ("pelvis_ty", "arm_add_r", "arm_add_l", "elbow_flex_r", "elbow_flex_l", "knee_angle_r")
    pose = np.array([0.94 * SCALE, -10.0, -12.0, 12.0, 8.0, 3.0])
    still = Coordinates(names, np.tile(pose, (40, 1)), np.arange(40) / 30.0)
    res = scale_model(render(truth_model, still, 30.0), HEIGHT_M, 70.0, tmp_path)
    for body, factors in res.scale_factors.items():
        assert factors == pytest.approx((SCALE,) * 3, rel=0.01), body
    assert res.marker_rms_m is not None and res.marker_rms_m < 1e-3
    plain = ScalingConfig(match_static_pose=False)
    off = scale_model(render(truth_model, still, 30.0), HEIGHT_M, 70.0, tmp_path, config=plain)
    assert off.scale_factors["humerus_r"][0] > 1.05 * SCALE  # what the pose matching fixes


def test_a_lost_marker_drops_its_pairs_only(static: MarkerTrajectories, tmp_path: Path) -> None:
    keep = [n for n in static.names if n != "r_5meta_study"]
    res = scale_model(static.select(keep), HEIGHT_M, 70.0, tmp_path)
    assert res.dropped == ("foot: r_calc_study-r_5meta_study", "marker r_5meta_study")
    assert res.scale_factors["calcn_r"] == pytest.approx((SCALE,) * 3, rel=0.01)


def test_a_measurement_without_pairs_is_named(static: MarkerTrajectories, tmp_path: Path) -> None:
    keep = [n for n in static.names if n not in ("RShoulder", "LShoulder")]
    with pytest.raises(ScalingError, match="'torsoXY' has no usable marker pair.*RShoulder"):
        scale_model(static.select(keep), HEIGHT_M, 70.0, tmp_path)


def test_millimetres_read_as_metres_are_refused(static: MarkerTrajectories, tmp_path: Path) -> None:
    big = MarkerTrajectories(static.names, static.positions * 1000, static.rate_hz, static.times)
    with pytest.raises(ScalingError, match="millimetres read as metres"):
        scale_model(big, HEIGHT_M, 70.0, tmp_path)


@pytest.mark.parametrize(("height", "mass"), [(3.0, 70.0), (175.0, 70.0), (1.75, 5.0)])
def test_implausible_subject_is_refused(
    static: MarkerTrajectories, tmp_path: Path, height: float, mass: float
) -> None:
    with pytest.raises(SubjectError, match="metres|kg"):
        scale_model(static, height, mass, tmp_path)


def test_a_height_the_markers_disagree_with_is_refused(
    static: MarkerTrajectories, tmp_path: Path
) -> None:
    with pytest.raises(ScalingError, match=r"stands 1\.84 m tall .* 2\.40 m"):
        scale_model(static, 2.4, 70.0, tmp_path)
    assert not (tmp_path / "scaled_lstm.osim").exists()


def test_scale_factor_checks_name_segments_and_causes() -> None:
    cfg = ScalingConfig()
    even = {b: (1.0, 1.0, 1.0) for b in ("pelvis", "femur_r", "femur_l", "tibia_r", "tibia_l")}
    check_scale_factors(even, 1.70, 1.70, cfg)
    with pytest.raises(ScalingError, match="pelvis .*millimetres read as metres"):
        check_scale_factors({b: (1000.0,) * 3 for b in even}, 1.70, 1.70, cfg)
    with pytest.raises(ScalingError, match=r"tibia_l \(1\.9, 1\.9, 1\.9\).*only these segments"):
        check_scale_factors({**even, "tibia_l": (1.9,) * 3}, 1.70, 1.70, cfg)
    with pytest.raises(ScalingError, match="left and right differ.*femur.*swapped"):
        check_scale_factors({**even, "femur_l": (1.3,) * 3}, 1.70, 1.70, cfg)


# --- inverse kinematics ------------------------------------------------------------------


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


def test_unknown_marker_set(static: MarkerTrajectories, tmp_path: Path) -> None:
    with pytest.raises(MarkerSetError, match="lstm, body25"):
        scale_model(static, HEIGHT_M, 70.0, tmp_path, markerset="coco")


def test_scaling_and_ik_on_a_synthetic_subject(tmp_path: Path) -> None:
    """pipeline.synthetic.trials's subject: arms down in the static trial, Body25 keypoints."""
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
