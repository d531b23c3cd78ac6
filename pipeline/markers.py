"""Names and orders of the video keypoints and the enhancer's anatomical markers.

The feature/response orders below are the ones OpenCap's v0.3 marker enhancer was
trained with (body = ``v0.3_lower``, arm = ``v0.3_upper``); do not reorder them.
"""

from __future__ import annotations

from typing import Final

from pipeline.errors import FeatureSetError

#: The 20 video keypoints, in markerflow's canonical order. ``midHip`` is the root.
KEYPOINTS: Final[tuple[str, ...]] = (
    "Neck",
    "RShoulder",
    "LShoulder",
    "RElbow",
    "LElbow",
    "RWrist",
    "LWrist",
    "midHip",
    "RHip",
    "LHip",
    "RKnee",
    "LKnee",
    "RAnkle",
    "LAnkle",
    "RHeel",
    "LHeel",
    "RSmallToe",
    "LSmallToe",
    "RBigToe",
    "LBigToe",
)

ROOT: Final[str] = "midHip"
#: The root is the midpoint of these two keypoints.
ROOT_PAIR: Final[tuple[str, str]] = ("RHip", "LHip")

#: Body model: 15 keypoints in (plus height and mass), 35 markers out.
BODY_FEATURES: Final[tuple[str, ...]] = (
    "Neck",
    "RShoulder",
    "LShoulder",
    "RHip",
    "LHip",
    "RKnee",
    "LKnee",
    "RAnkle",
    "LAnkle",
    "RHeel",
    "LHeel",
    "RSmallToe",
    "LSmallToe",
    "RBigToe",
    "LBigToe",
)
BODY_RESPONSES: Final[tuple[str, ...]] = (
    "r.ASIS_study",
    "L.ASIS_study",
    "r.PSIS_study",
    "L.PSIS_study",
    "r_knee_study",
    "r_mknee_study",
    "r_ankle_study",
    "r_mankle_study",
    "r_toe_study",
    "r_5meta_study",
    "r_calc_study",
    "L_knee_study",
    "L_mknee_study",
    "L_ankle_study",
    "L_mankle_study",
    "L_toe_study",
    "L_calc_study",
    "L_5meta_study",
    "r_shoulder_study",
    "L_shoulder_study",
    "C7_study",
    "r_thigh1_study",
    "r_thigh2_study",
    "r_thigh3_study",
    "L_thigh1_study",
    "L_thigh2_study",
    "L_thigh3_study",
    "r_sh1_study",
    "r_sh2_study",
    "r_sh3_study",
    "L_sh1_study",
    "L_sh2_study",
    "L_sh3_study",
    "RHJC_study",
    "LHJC_study",
)

#: The body sub-model's input keypoints, by the name an enhancer declares (its manifest entry's
#: or card's ``features``). ``body-15`` is v0.3's; ``body-13-no-small-toe`` is for layouts
#: that detect no small toe (BlazePose), so none has to be derived for the enhancer.
FEATURE_SETS: Final[dict[str, tuple[str, ...]]] = {
    "body-15": BODY_FEATURES,
    "body-13-no-small-toe": tuple(n for n in BODY_FEATURES if "SmallToe" not in n),
}
#: What an enhancer that declares no feature set was trained with (v0.3's entry declares none).
DEFAULT_FEATURES: Final[str] = "body-15"

#: Arm model: 7 keypoints in (plus height and mass), 8 markers out.
ARM_FEATURES: Final[tuple[str, ...]] = (
    "Neck",
    "RShoulder",
    "LShoulder",
    "RElbow",
    "LElbow",
    "RWrist",
    "LWrist",
)
ARM_RESPONSES: Final[tuple[str, ...]] = (
    "r_lelbow_study",
    "r_melbow_study",
    "r_lwrist_study",
    "r_mwrist_study",
    "L_lelbow_study",
    "L_melbow_study",
    "L_lwrist_study",
    "L_mwrist_study",
)

#: The 43 anatomical markers the enhancer produces: body responses, then arm responses.
ANATOMICAL_MARKERS: Final[tuple[str, ...]] = BODY_RESPONSES + ARM_RESPONSES

#: Markers on each foot; the paper doubles their weight in the training loss.
FOOT_MARKERS: Final[tuple[str, ...]] = (
    "r_toe_study",
    "r_5meta_study",
    "r_calc_study",
    "L_toe_study",
    "L_5meta_study",
    "L_calc_study",
)

#: The 18 rotational degrees of freedom the paper scores, and the 3 pelvis translations.
ROTATIONAL_DOFS: Final[tuple[str, ...]] = (
    "L5_S1_Flex_Ext",
    "L5_S1_Lat_Bending",
    "L5_S1_axial_rotation",
    "pelvis_tilt",
    "pelvis_list",
    "pelvis_rotation",
    "hip_flexion_r",
    "hip_adduction_r",
    "hip_rotation_r",
    "hip_flexion_l",
    "hip_adduction_l",
    "hip_rotation_l",
    "knee_angle_r",
    "knee_angle_l",
    "ankle_angle_r",
    "ankle_angle_l",
    "subtalar_angle_r",
    "subtalar_angle_l",
)
TRANSLATIONAL_DOFS: Final[tuple[str, ...]] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


def indices(names: tuple[str, ...], within: tuple[str, ...] = KEYPOINTS) -> list[int]:
    """Positions of ``names`` inside ``within``; raises KeyError naming the first missing one."""
    lookup = {name: i for i, name in enumerate(within)}
    missing = [n for n in names if n not in lookup]
    if missing:
        raise KeyError(f"not in the marker list: {', '.join(missing)}")
    return [lookup[n] for n in names]


def feature_set(name: str) -> tuple[str, ...]:
    """The body keypoints of feature set ``name``; raises FeatureSetError for an unknown one."""
    if name not in FEATURE_SETS:
        raise FeatureSetError(f"unknown feature set {name!r}; known: {', '.join(FEATURE_SETS)}")
    return FEATURE_SETS[name]
