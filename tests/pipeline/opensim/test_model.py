"""The OpenSim model helpers of pipeline.opensim.model on the generic Pose2Sim model (real
OpenSim, no tool run): loading, markers, uniform scaling and the stature it implies, the
trimmed IK copy, and default poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import ModelAssetError, ScalingError
from pipeline.opensim.model import (
    GENERIC_HEIGHT_M,
    add_markers,
    load_model,
    scale_uniformly,
    set_default_pose,
    standing_height_m,
    trim_for_ik,
)
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates

LEG_BODIES = {"pelvis", "femur_r", "tibia_r", "calcn_r", "femur_l", "tibia_l", "calcn_l"}


def _generic() -> osim.Model:
    files = markerset_files("lstm")
    return add_markers(load_model(files.model), files.markers)


def _markers_on(model: osim.Model, bodies: set[str]) -> list[str]:
    ms = model.getMarkerSet()
    return [
        ms.get(i).getName()
        for i in range(ms.getSize())
        if ms.get(i).getParentFrame().findBaseFrame().getName() in bodies
    ]


def test_a_missing_model_is_a_model_asset_error(tmp_path: Path) -> None:
    with pytest.raises(ModelAssetError, match="cannot load the OpenSim model"):
        load_model(tmp_path / "none.osim")


def test_markers_are_added_once() -> None:
    files = markerset_files("lstm")
    once, twice = _generic(), add_markers(_generic(), files.markers)  # kept alive for their sets
    n = osim.MarkerSet(str(files.markers)).getSize()
    assert once.getMarkerSet().getSize() == twice.getMarkerSet().getSize() == n


def test_uniform_scaling_scales_the_stature() -> None:
    generic = _generic()
    assert standing_height_m(generic, generic, GENERIC_HEIGHT_M) == pytest.approx(GENERIC_HEIGHT_M)
    scaled = scale_uniformly(_generic(), 1.1)
    assert standing_height_m(scaled, generic, GENERIC_HEIGHT_M) == pytest.approx(
        1.1 * GENERIC_HEIGHT_M, rel=1e-6
    )


def test_trim_removes_bodies_no_used_marker_rides_on() -> None:
    model = _generic()
    pro_sup = np.degrees(model.getCoordinateSet().get("pro_sup_r").getDefaultValue())
    used = _markers_on(model, LEG_BODIES)
    trim = trim_for_ik(model, used)
    left = {b.getName() for b in model.getBodySet()}
    assert LEG_BODIES <= left and not {"head", "hand_r", "humerus_l", "toes_r"} & left
    assert {"head", "hand_r", "toes_r"} <= set(trim.removed_bodies)
    removed = dict(trim.removed_coordinates)
    assert removed["pro_sup_r"] == pytest.approx(pro_sup) and pro_sup > 80  # in degrees
    assert "hip_flexion_r" not in removed and "neck_flexion" in removed
    assert model.getForceSet().getSize() == 0
    assert not any(c.get_clamped() for c in model.getCoordinateSet())
    assert set(_markers_on(model, left)) == set(used)  # markers on removed bodies went too
    with pytest.raises(ScalingError, match="no head or feet"):
        standing_height_m(model, _generic(), GENERIC_HEIGHT_M)


def test_trim_without_pruning_only_unclamps() -> None:
    model = _generic()
    n_bodies = model.getBodySet().getSize()
    trim = trim_for_ik(model, [], prune=False)
    assert trim.removed_bodies == () and trim.removed_coordinates == ()
    assert model.getBodySet().getSize() == n_bodies
    assert not any(c.get_clamped() for c in model.getCoordinateSet())
    clamped = _generic()
    trim_for_ik(clamped, [], prune=False, unclamp=False)
    assert any(c.get_clamped() for c in clamped.getCoordinateSet())


def test_default_pose_from_coordinates_is_clamped_and_from_a_model_copied() -> None:
    model = _generic()
    knee = model.getCoordinateSet().get("knee_angle_r")
    names = ("knee_angle_r", "hip_flexion_r", "nothing")
    pose = Coordinates(names, np.array([[30.0, -1e4, 1.0]]), np.zeros(1))
    set_default_pose(model, pose)
    assert np.degrees(knee.getDefaultValue()) == pytest.approx(30.0)
    hip = model.getCoordinateSet().get("hip_flexion_r")
    assert hip.getDefaultValue() == pytest.approx(hip.getRangeMin())
    other = set_default_pose(_generic(), model)
    assert other.getCoordinateSet().get("knee_angle_r").getDefaultValue() == pytest.approx(
        knee.getDefaultValue()
    )
