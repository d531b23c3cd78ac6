"""Other tools' world frames -> markerflow's (Y up, metres): up axes and length units.

Imported calibrations say neither their up axis nor, for anipose and FreeMoCap, their length
unit (a board measured in mm gives translations in mm). Both can be read from the rig itself:
cameras are mounted upright, so the image "up" of every camera points roughly along the
world's up; and a capture room is metres across, never kilometres.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np

from pipeline.camera import Camera, to_world
from pipeline.errors import CalibrationError

UpAxis = Literal["y", "z", "-y", "-z"]

#: World-from-source rotations taking each source up axis to +Y (all proper rotations).
#: ``z`` is Pose2Sim's ``zup2yup`` cycle, new (x, y, z) = old (y, z, x).
UP_TO_YUP: dict[str, np.ndarray] = {
    "y": np.eye(3),
    "z": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),
    "-y": np.diag([1.0, -1.0, -1.0]),  # an OpenCV camera's frame: y down
    "-z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}
ZUP_TO_YUP = UP_TO_YUP["z"]

#: A camera's image up must lie this close to a world axis for ``auto`` to pick it.
MAX_UP_TILT_DEG = 35.0

#: Camera distances from the world origin: metres below the first, mm above the second.
_METRES_BELOW = 30.0
_MM_ABOVE = 200.0


def camera_up_direction(cameras: Sequence[Camera]) -> np.ndarray:
    """``(3,)`` unit mean image-up direction (a camera's -y axis) in the world frame.

    Pitch towards the subject tilts each camera's up the other way, so around a subject the
    tilts cancel and the mean points up.
    """
    ups = np.stack([-c.R[1] for c in cameras])
    mean = ups.mean(axis=0)
    norm = np.linalg.norm(mean)
    if norm < 1e-6:
        raise CalibrationError(
            "the cameras' image-up directions cancel out; give the up axis (--source-up)"
        )
    return mean / norm


def detect_up_axis(cameras: Sequence[Camera], source: str) -> UpAxis:
    """The signed world axis (``y``, ``z``, ``-y``, ``-z``) the cameras' image up follows."""
    up = camera_up_direction(cameras)
    axis = int(np.argmax(np.abs(up)))
    tilt = float(np.degrees(np.arccos(min(1.0, abs(up[axis])))))
    names = {1: "y", 2: "z"}
    if axis not in names or tilt > MAX_UP_TILT_DEG:
        raise CalibrationError(
            f"{source}: cannot tell the world's up axis from the cameras (their mean image-up "
            f"is {np.round(up, 2).tolist()}); convert it with `markerflow calibrate import "
            "--toml FILE --source-up y|z|-y|-z`"
        )
    sign = "" if up[axis] > 0 else "-"
    return f"{sign}{names[axis]}"  # type: ignore[return-value]


def detect_translation_to_m(cameras: Sequence[Camera], source: str) -> float:
    """1.0 when the camera centres are metres from the origin, 1e-3 when millimetres."""
    distance = float(np.median([np.linalg.norm(c.centre_m) for c in cameras]))
    if distance <= _METRES_BELOW:
        return 1.0
    if distance >= _MM_ABOVE:
        return 1e-3
    raise CalibrationError(
        f"{source}: cameras are a median {distance:g} units from the origin, which is neither "
        "metres nor millimetres; convert it with `markerflow calibrate import --toml FILE "
        "--translation-to-m UNIT`"
    )


def to_markerflow_world(
    cameras: Sequence[Camera], up: UpAxis, translation_to_m: float
) -> list[Camera]:
    """Scale translations to metres and rotate ``up`` to +Y."""
    world_from_source = UP_TO_YUP[up]
    return [
        to_world(c.with_extrinsics(c.R, c.t * translation_to_m), world_from_source) for c in cameras
    ]
