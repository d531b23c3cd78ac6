"""The ground truth the scaling and IK tests recover: the generic model with the LSTM and
Body25 markers, scaled uniformly by SCALE, posed at known coordinates (real OpenSim)."""

from __future__ import annotations

import numpy as np
import opensim as osim

from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT
from pipeline.opensim.model import GENERIC_HEIGHT_M, marker_positions
from pipeline.trajectories import Coordinates, MarkerTrajectories

SCALE = 1.08
HEIGHT_M = GENERIC_HEIGHT_M * SCALE
RATE_HZ = 60.0
TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


def render(model: osim.Model, coords: Coordinates, rate_hz: float = RATE_HZ) -> MarkerTrajectories:
    """The 43 anatomical markers and the 20 keypoints (midHip = Body25's CHip) at ``coords``."""
    names = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)
    traj = marker_positions(model, coords, names, rate_hz)
    return MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, traj.positions, rate_hz, traj.times)


def motion(n_frames: int = 30, **curves: np.ndarray) -> Coordinates:
    """Coordinates over ``n_frames`` at 60 Hz; ``curves`` are functions of s = sin(2 pi t/0.5)."""
    names = tuple(curves)
    return Coordinates(names, np.stack([curves[n] for n in names], axis=1), t(n_frames))


def t(n: int) -> np.ndarray:
    return np.arange(n) / RATE_HZ


S = np.sin(2 * np.pi * t(30) / 0.5)
C = np.cos(2 * np.pi * t(30) / 0.5)
GAIT = {
    "pelvis_tilt": 5 * S,
    "pelvis_list": 3 * C,
    "pelvis_rotation": 20 * S,
    "pelvis_tx": 0.6 * t(30),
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
