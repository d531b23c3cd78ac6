"""The motion library's vocabulary: the model's coordinates and their sign conventions, and
what a motion is (its spec, its curves and its support plan).

The model's sign conventions, checked by forward kinematics (both sides mirrored):
hip_flexion/knee_angle/elbow_flex + flexion; ankle_angle + dorsiflexion; hip_adduction +
adduction; hip_rotation/arm_rot + internal; subtalar + inversion; mtp + toes down;
arm_flex + flexion; arm_add - abduction (0 = arm at the side); pro_sup 0 = supinated, 90 =
thumb forward; pelvis_tilt + posterior (trunk back); pelvis_list + right side down;
pelvis_rotation, L5_S1_axial_rotation, neck_rotation + turn left; L5_S1_Flex_Ext and
neck_flexion + extension; L5_S1_Lat_Bending + bend right. Forward is +X, up +Y, right +Z.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np

from pipeline.trajectories import Coordinates

#: Every coordinate of Model_Pose2Sim_simple.osim, in the model's order.
COORDINATES: Final[tuple[str, ...]] = (
    "pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz",
    "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
    "subtalar_angle_r", "mtp_angle_r",
    "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l", "ankle_angle_l",
    "subtalar_angle_l", "mtp_angle_l",
    "L5_S1_Flex_Ext", "L5_S1_Lat_Bending", "L5_S1_axial_rotation",
    "neck_flexion", "neck_bending", "neck_rotation",
    "arm_flex_r", "arm_add_r", "arm_rot_r", "elbow_flex_r", "pro_sup_r", "wrist_flex_r",
    "wrist_dev_r",
    "arm_flex_l", "arm_add_l", "arm_rot_l", "elbow_flex_l", "pro_sup_l", "wrist_flex_l",
    "wrist_dev_l",
)  # fmt: skip
TRANSLATIONS: Final[tuple[str, ...]] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
#: Coordinates that are not 0 in the neutral pose: forearms thumb-forward (the model default).
NEUTRAL_DEG: Final[dict[str, float]] = {"pro_sup_r": 90.0, "pro_sup_l": 90.0}
#: Coordinates the library may drive past the generic model's range (the model does not clamp
#: them): lying and rolling need the pelvis beyond +-90 deg, turning motions accumulate
#: pelvis_rotation, long walks leave the +-5 m pelvis_tx range, arm raises pass 90 deg.
EXCEEDS_MODEL_RANGE: Final[tuple[str, ...]] = (
    "pelvis_tilt",
    "pelvis_rotation",
    "pelvis_tx",
    "pelvis_tz",
    "arm_flex_r",
    "arm_flex_l",
)
GRAVITY_MPS2: Final[float] = 9.80665


class Support(StrEnum):
    """How pipeline.synthetic.trials places a motion on the floor."""

    FEET = "feet"  # stance feet planted without slip; ballistic flight where contact is False
    BODY = "body"  # lying: the lowest body point on the floor; horizontal path prescribed


@dataclass(frozen=True)
class MotionSpec:
    name: str
    in_distribution: bool
    default_duration_s: float
    support: Support
    description: str


@dataclass(frozen=True)
class Motion:
    """A motion before it is put on the floor.

    coordinates: ``(T, C)`` over COORDINATES, degrees; pelvis_ty is 0, and pelvis_tx/tz hold
    the prescribed path for Support.BODY motions (0 for Support.FEET), in metres for the
    generic (scale 1) model. foot_weight: ``(T, 2)`` share of the body weight on the right
    and left foot (0 in swing, both 0 in flight, ramps across double support).
    heading_deg, floor_m, flight_speed_mps: ``(T,)``; floor_m is the floor height under the
    feet while in contact (a box for drop_jump); flight_speed_mps is the forward speed during
    a flight, NaN to carry the stance speed over.
    """

    spec: MotionSpec
    coordinates: Coordinates
    heading_deg: np.ndarray
    foot_weight: np.ndarray
    floor_m: np.ndarray
    flight_speed_mps: np.ndarray

    @property
    def contact(self) -> np.ndarray:
        """``(T,)`` True where at least one foot is on the floor."""
        return self.foot_weight.sum(axis=1) > 0
