"""Import Qualisys ``.qca.txt`` calibrations (XML), as Pose2Sim's demos ship them.

The file, one ``cameras/camera`` element per camera (``serial`` names it)::

    <camera serial="cam01" model="none" ...>
      <fov_video left="0" top="0" right="1087" bottom="1919"/>   # inclusive pixel bounds
      <transform x=.. y=.. z=..  r11=.. ... r33=../>             # camera pose, world mm, Z up
      <intrinsic focalLengthU=.. focalLengthV=.. centerPointU=.. centerPointV=..
                 radialDistortion1..3=.. tangentalDistortion1..2=.. skew=../>
    </camera>

- **Units.** Intrinsics are in Qualisys sub-pixels, 64 per pixel. The principal point is on
  the full sensor, so the video's field of view (``fov_video`` left/top) is subtracted.
- **Distortion.** The coefficients are divided by 64 too. That is what Pose2Sim's reader does
  and what its writer (``calib_toml_to_qca``, which made the demos' files) multiplies by.
- **Extrinsics.** ``transform`` holds the camera centre (mm) and a rotation whose rows take
  world to a camera frame with y up and z backwards. A half turn about x gives OpenCV's
  camera frame (y down, z forward).
- **World.** Qualisys's world is Z up. Pose2Sim's ``zup2yup`` axis cycle turns it Y up.

Only video cameras are kept: ``model`` absent, ``"none"``, or naming a video camera. Marker
cameras (a Miqus M3, say) film no video. Skew is ignored, as Pose2Sim does.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from pipeline.calibration.world_frame import ZUP_TO_YUP
from pipeline.camera import Camera, to_world, unique_cameras
from pipeline.errors import CalibrationError

#: Qualisys stores intrinsics in 1/64-pixel units.
SUBPIXELS_PER_PIXEL = 64.0

#: Qualisys camera frame (y up, z backwards) -> OpenCV's (y down, z forward): half turn about x.
_QUALISYS_TO_OPENCV_CAMERA = np.diag([1.0, -1.0, -1.0])

_ROTATION_KEYS = tuple(f"r{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))


def _attr(element: ET.Element | None, key: str, where: str) -> float:
    if element is None:
        raise CalibrationError(f"{where}: missing element for {key!r}")
    raw = element.get(key)
    if raw is None:
        raise CalibrationError(f"{where}: <{element.tag}> has no {key!r} attribute")
    try:
        return float(raw)
    except ValueError:
        raise CalibrationError(f"{where}: <{element.tag}> {key}={raw!r} is not a number") from None


def _is_video_camera(camera: ET.Element) -> bool:
    model = camera.get("model")
    return model is None or any(word in model.lower() for word in ("video", "none"))


def _natural_key(name: str) -> list[int | str]:
    """``cam2`` before ``cam10``."""
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


def camera_from_qca(element: ET.Element, source: str) -> Camera:
    """One ``<camera>`` element -> a camera in the Qualisys Z-up world (metres)."""
    name = element.get("serial") or element.get("id")
    if not name:
        raise CalibrationError(f"{source}: a <camera> has no 'serial' attribute to name it")
    where = f"{source}: camera {name!r}"
    fov = element.find("fov_video")
    left, top = _attr(fov, "left", where), _attr(fov, "top", where)
    width = _attr(fov, "right", where) - left + 1
    height = _attr(fov, "bottom", where) - top + 1
    intr = element.find("intrinsic")
    fu, fv, cu, cv = (
        _attr(intr, key, where) / SUBPIXELS_PER_PIXEL
        for key in ("focalLengthU", "focalLengthV", "centerPointU", "centerPointV")
    )
    K = [[fu, 0.0, cu - left], [0.0, fv, cv - top], [0.0, 0.0, 1.0]]
    dist = [
        _attr(intr, key, where) / SUBPIXELS_PER_PIXEL if intr.get(key) is not None else 0.0
        for key in (
            "radialDistortion1",
            "radialDistortion2",
            "tangentalDistortion1",
            "tangentalDistortion2",
            "radialDistortion3",
        )
    ]
    transform = element.find("transform")
    rows = np.array([_attr(transform, key, where) for key in _ROTATION_KEYS]).reshape(3, 3)
    centre_m = np.array([_attr(transform, key, where) for key in "xyz"]) / 1000.0
    R = _QUALISYS_TO_OPENCV_CAMERA @ rows
    try:
        return Camera(name, K, dist, (width, height), R, -R @ centre_m)
    except CalibrationError as exc:
        raise CalibrationError(f"{source}: {exc}") from exc


def load_qca(path: str | Path) -> list[Camera]:
    """Read a Qualisys ``.qca.txt``; video cameras in natural order of their serials, in
    markerflow's Y-up metre world (``pipeline.camera``)."""
    path = Path(path)
    try:
        root = ET.fromstring(path.read_bytes())
    except ET.ParseError as exc:
        raise CalibrationError(f"{path}: not a Qualisys .qca.txt (invalid XML: {exc})") from exc
    elements = root.findall("cameras/camera")
    if not elements:
        raise CalibrationError(f"{path}: no <cameras><camera> elements; not a Qualisys .qca.txt")
    video = [e for e in elements if _is_video_camera(e)]
    if not video:
        models = sorted({e.get("model", "") for e in elements})
        raise CalibrationError(
            f"{path}: none of its {len(elements)} cameras films video (models {models}); "
            "markerless capture needs the video cameras' calibration"
        )
    cameras = sorted(
        (camera_from_qca(e, str(path)) for e in video), key=lambda c: _natural_key(c.name)
    )
    return unique_cameras([to_world(c, ZUP_TO_YUP) for c in cameras], str(path))
