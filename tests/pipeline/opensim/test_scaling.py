"""OpenSim scaling (pipeline.opensim.scaling) recovers the uniformly scaled truth subject
(tests/pipeline/opensim/uniform_subject.py) and refuses what cannot be scaled."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import MarkerSetError, ScalingError, SubjectError
from pipeline.opensim.scaling import ScalingResult, check_scale_factors, scale_model
from pipeline.stage_configs import ScalingConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories
from tests.pipeline.opensim.uniform_subject import HEIGHT_M, SCALE, render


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


def test_unknown_marker_set(static: MarkerTrajectories, tmp_path: Path) -> None:
    with pytest.raises(MarkerSetError, match="lstm, body25"):
        scale_model(static, HEIGHT_M, 70.0, tmp_path, markerset="coco")
