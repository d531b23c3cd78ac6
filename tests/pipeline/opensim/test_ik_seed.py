"""Where IK starts (pipeline.opensim.ik_seed): the pelvis fitted to the first frame's markers
(a subject facing away solved from there: tests/pipeline/opensim/test_ik_chunks.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT
from pipeline.opensim.ik_seed import seed_root_pose
from pipeline.opensim.model import add_markers, load_model, marker_positions, scale_uniformly
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates

NAMES = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)
PELVIS = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz")


def _model():
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    return scale_uniformly(add_markers(load_model(lstm.model), lstm.markers, body25.markers), 1.05)


def _walk(n: int, heading_deg: float) -> Coordinates:
    t = np.arange(n) / 60.0
    s = np.sin(2 * np.pi * t)
    curves = {
        "pelvis_tilt": 6 + 3 * s,
        "pelvis_list": -4 + 2 * s,
        "pelvis_rotation": heading_deg + 8 * s,
        "pelvis_tx": 0.4 + 1.2 * t,
        "pelvis_ty": 0.95 + 0.02 * s,
        "pelvis_tz": -0.3 + 0.1 * t,
        "hip_flexion_r": 10 + 25 * s,
        "knee_angle_r": 30 + 25 * s,
        "hip_flexion_l": 10 - 25 * s,
        "knee_angle_l": 30 - 25 * s,
        "arm_flex_r": -20 * s,
        "elbow_flex_r": 40 + 20 * s,
    }
    return Coordinates(tuple(curves), np.stack(list(curves.values()), axis=1), t)


@pytest.mark.parametrize("heading_deg", [0.0, -107.0, 176.0])
def test_the_seed_puts_the_pelvis_on_the_first_frame(heading_deg: float) -> None:
    truth = _walk(1, heading_deg)
    markers = marker_positions(_model(), truth, NAMES, 60.0)
    markers.positions[0, NAMES.index("r.ASIS_study")] = np.nan  # three pelvis markers are enough
    model = _model()  # in its default pose, as IK gets it
    got = seed_root_pose(model, markers.names, markers.positions[0])
    assert got is not None
    want = {n: truth.column(n)[0] for n in PELVIS}
    for n in PELVIS[:3]:  # the other joints do not move the pelvis markers: an exact fit
        assert np.degrees(got[n]) == pytest.approx(want[n], abs=1e-6), n
        assert model.getCoordinateSet().get(n).getDefaultValue() == pytest.approx(got[n])
    for n in PELVIS[3:]:
        assert got[n] == pytest.approx(want[n], abs=1e-9), n


def test_no_seed_without_three_pelvis_markers() -> None:
    markers = marker_positions(_model(), _walk(1, 30.0), NAMES, 60.0)
    pelvis = [i for i, n in enumerate(NAMES) if n.endswith(("ASIS_study", "PSIS_study"))]
    markers.positions[0, pelvis] = np.nan  # leaves the hip joint centres: two points
    model = _model()
    assert seed_root_pose(model, markers.names, markers.positions[0]) is None
    assert model.getCoordinateSet().get("pelvis_rotation").getDefaultValue() == 0.0
