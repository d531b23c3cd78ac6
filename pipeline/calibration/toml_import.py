"""Import calibrations made by other tools: anipose / Pose2Sim / FreeMoCap / Caliscope TOML
and OpenCap pickles (Qualisys ``.qca.txt``: ``pipeline.calibration.qualisys``).

Every importer returns ``Camera`` objects in markerflow's Y-up, metre world frame
(``pipeline.camera``).

TOML layouts read:

- **anipose / Pose2Sim / FreeMoCap**: one top-level table per camera, ``[cam_0]`` or
  ``[cam01]``, with ``name``, ``size`` [w, h], ``matrix``, ``distortions`` (Pose2Sim writes
  4), ``rotation`` (Rodrigues, world -> camera), ``translation`` and ``fisheye``;
  ``[metadata]`` is skipped. Pose2Sim's world is Z up in metres; FreeMoCap's and anipose's
  are in the board's unit (often mm) and frame.
- **Caliscope** ``camera_array.toml``: ``[cameras.0]``, ``[cameras.1]``... with ``cam_id``,
  ``size``, ``matrix``, ``distortions``, ``rotation`` (Rodrigues, or a 3x3 matrix in older
  files) and ``translation`` (metres), world -> camera. Its older ``config.toml`` keeps the
  same fields in ``[cam_0]`` tables beside ``[charuco]`` and others, which are skipped.
  Cameras marked ``ignore = true`` are left out.
"""

from __future__ import annotations

import logging
import pickle
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from pipeline.calibration.checkerboard import Placement, board_to_world
from pipeline.calibration.qualisys import load_qca
from pipeline.calibration.world_frame import (
    UpAxis,
    detect_translation_to_m,
    detect_up_axis,
    to_markerflow_world,
)
from pipeline.camera import Camera, field_array, load_cameras, to_world, unique_cameras
from pipeline.errors import CalibrationError

log = logging.getLogger(__name__)

SourceUp = Literal["auto", "y", "z", "-y", "-z"]
_CAMERA_FIELDS = ("size", "matrix", "distortions", "rotation", "translation")


@dataclass(frozen=True)
class ImportedCalibration:
    """Cameras in markerflow's world, and how the source file's frame was read."""

    cameras: tuple[Camera, ...]
    layout: Literal["anipose", "caliscope"]
    up: UpAxis
    translation_to_m: float


def _rotation(value: Any, name: str) -> np.ndarray:
    """A Rodrigues vector (3,) or a rotation matrix (3, 3) -> (3, 3)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"camera {name!r}: field 'rotation' is not numeric") from None
    if arr.shape == (3, 3):
        return field_array(arr, (3, 3), name, "rotation")
    return cv2.Rodrigues(field_array(np.ravel(arr), (3,), name, "rotation"))[0]


def _camera_from_table(entry: Mapping[str, Any], name: str, where: str) -> Camera:
    missing = [f for f in _CAMERA_FIELDS if entry.get(f) is None]
    if missing:
        raise CalibrationError(f"{where}: camera {name!r}: missing {missing}")
    if entry.get("fisheye", False):
        raise CalibrationError(f"{where}: camera {name!r}: fisheye models are not supported")
    try:
        return Camera(
            name,
            entry["matrix"],
            np.ravel(np.asarray(entry["distortions"], dtype=float)),
            np.round(np.asarray(entry["size"], dtype=float)),
            _rotation(entry["rotation"], name),
            field_array(np.ravel(entry["translation"]), (3,), name, "translation"),
        )
    except (TypeError, ValueError) as exc:
        raise CalibrationError(f"{where}: camera {name!r}: {exc}") from exc
    except CalibrationError as exc:
        raise CalibrationError(f"{where}: {exc}") from exc


def _tables(doc: Mapping[str, Any]) -> tuple[Literal["anipose", "caliscope"], list[tuple]]:
    """``(layout, [(name, table), ...])`` of the camera tables, in file order."""
    nested = doc.get("cameras")
    if isinstance(nested, dict) and all(isinstance(v, dict) for v in nested.values()):
        return "caliscope", [(f"cam_{key}", entry) for key, entry in nested.items()]
    layout: Literal["anipose", "caliscope"] = "anipose"
    found = []
    for section, entry in doc.items():
        if not isinstance(entry, dict) or not any(f in entry for f in _CAMERA_FIELDS):
            continue  # [metadata], Caliscope's [charuco], [capture_volume], ...
        if "port" in entry or "cam_id" in entry:
            layout = "caliscope"
        found.append((str(entry.get("name", section)), entry))
    return layout, found


def read_toml(
    path: str | Path, source_up: SourceUp = "auto", translation_to_m: float | None = None
) -> ImportedCalibration:
    """Import an anipose / Pose2Sim / FreeMoCap / Caliscope calibration TOML.

    ``source_up``: the file's world up axis; ``auto`` reads it from the cameras' image-up
    directions (``pipeline.calibration.world_frame``). ``translation_to_m``: the translation unit
    (1e-3 for mm); ``None`` tells metres from millimetres by the cameras' distance from the
    origin.
    """
    if source_up not in ("auto", "y", "z", "-y", "-z"):
        raise CalibrationError(f"source_up must be auto, y, z, -y or -z, got {source_up!r}")
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise CalibrationError(f"{path}: not valid TOML ({exc})") from exc
    layout, tables = _tables(doc)
    ignored = [name for name, entry in tables if entry.get("ignore", False)]
    if ignored:
        log.info("%s: leaving out camera(s) marked ignore: %s", path, ", ".join(ignored))
    source = [_camera_from_table(e, n, str(path)) for n, e in tables if n not in ignored]
    if not source:
        raise CalibrationError(f"{path}: no camera tables found")
    unique_cameras(source, str(path))
    scale = translation_to_m
    if scale is None:
        scale = detect_translation_to_m(source, str(path))
    elif not (np.isfinite(scale) and scale > 0):
        raise CalibrationError(f"translation_to_m must be positive, got {scale}")
    up = detect_up_axis(source, str(path)) if source_up == "auto" else source_up
    cameras = to_markerflow_world(source, up, scale)
    return ImportedCalibration(tuple(cameras), layout, up, scale)


def load_toml(
    path: str | Path, source_up: SourceUp = "auto", translation_to_m: float | None = None
) -> list[Camera]:
    """The cameras of ``read_toml``."""
    return list(read_toml(path, source_up, translation_to_m).cameras)


def load_calibration(path: str | Path) -> list[Camera]:
    """Any calibration file a session may name, by its suffix: our ``.json``, a TOML
    (``read_toml``, frame told from the cameras) or a Qualisys ``.qca.txt``."""
    path = Path(path)
    name = path.name.lower()
    if name.endswith(".json"):
        return load_cameras(path)
    if name.endswith(".toml"):
        return load_toml(path)
    if name.endswith(".qca.txt"):
        return load_qca(path)
    raise CalibrationError(
        f"{path.name}: not a calibration markerflow reads by name (.json, .toml, .qca.txt); "
        "convert OpenCap pickles with `markerflow calibrate import --opencap`"
    )


def cameras_from_opencap(
    params: Mapping[str, Mapping[str, Any]], placement: Placement
) -> list[Camera]:
    """Convert OpenCap camera dicts (``{camera name: params}``) to Y-up world cameras.

    OpenCap keys: ``intrinsicMat`` (3, 3), ``distortion`` (1, 5), ``imageSize`` [[h], [w]],
    ``rotation`` (3, 3) board -> camera, ``translation`` (3, 1) in **mm**, and optionally
    ``rotation_EulerAngles`` (a Rodrigues vector, used only when ``rotation`` is absent).
    OpenCap's world is the checkerboard frame; ``board_to_world(placement)`` rotates it to Y up.
    """
    board_cams = []
    for name, p in params.items():
        if not isinstance(p, Mapping):
            raise CalibrationError(
                f"OpenCap camera {name!r} has no parameters (calibration failed?)"
            )
        missing = [
            f for f in ("intrinsicMat", "distortion", "imageSize", "translation") if f not in p
        ]
        if "rotation" not in p and "rotation_EulerAngles" not in p:
            missing.append("rotation")
        if missing:
            raise CalibrationError(f"OpenCap camera {name!r}: missing field(s) {missing}")
        if "rotation" in p:
            R = p["rotation"]
        else:
            rvec = field_array(np.ravel(p["rotation_EulerAngles"]), (3,), name, "rvec")
            R = cv2.Rodrigues(rvec)[0]
        h, w = field_array(np.ravel(p["imageSize"]), (2,), name, "imageSize")
        t = field_array(np.ravel(p["translation"]), (3,), name, "translation") / 1000.0
        board_cams.append(Camera(str(name), p["intrinsicMat"], p["distortion"], (w, h), R, t))
    if not board_cams:
        raise CalibrationError("no OpenCap cameras given")
    world_from_board = board_to_world(placement, board_cams)
    return [to_world(c, world_from_board) for c in board_cams]


def load_opencap(paths: Sequence[str | Path], placement: Placement) -> list[Camera]:
    """Read OpenCap ``cameraIntrinsicsExtrinsics.pickle`` files, one per camera.

    Cameras are named after the file's folder (``Videos/Cam0/...`` -> ``Cam0``). Pickle runs
    code on load: only read files your own OpenCap sessions produced.
    """
    params = {}
    for path in map(Path, paths):
        with path.open("rb") as f:
            params[path.parent.name or path.stem] = pickle.load(f)
    if len(params) != len(paths):
        raise CalibrationError(
            "OpenCap pickles must sit in one folder per camera (Cam0, Cam1, ...)"
        )
    return cameras_from_opencap(params, placement)
