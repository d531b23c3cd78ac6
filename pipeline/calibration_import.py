"""Import calibrations made by other tools: anipose / Pose2Sim TOML and OpenCap pickles.

Every importer returns ``Camera`` objects in markerflow's Y-up, metre world frame
(``pipeline.camera``).
"""

from __future__ import annotations

import pickle
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

from pipeline.calibration import Placement, board_to_world
from pipeline.camera import Camera, field_array, to_world, unique_cameras
from pipeline.geometry_errors import CalibrationError

#: Pose2Sim's Z-up -> Y-up axis cycle (its ``zup2yup``): new (x, y, z) = old (y, z, x).
_ZUP_TO_YUP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def load_toml(
    path: str | Path, source_up: Literal["y", "z"] = "z", translation_to_m: float = 1.0
) -> list[Camera]:
    """Import an anipose / Pose2Sim calibration TOML.

    One table per camera with ``name``, ``size`` [w, h], ``matrix``, ``distortions``,
    ``rotation`` (Rodrigues, world -> camera) and ``translation``; ``[metadata]`` is skipped.
    ``source_up="z"`` (Pose2Sim's Z-up frame) applies Pose2Sim's ``zup2yup`` axis cycle;
    ``"y"`` keeps the axes. ``translation_to_m`` scales the translation (1e-3 for anipose
    files calibrated with square lengths in mm).
    """
    if source_up not in ("y", "z"):
        raise ValueError(f"source_up must be 'y' or 'z', got {source_up!r}")
    try:
        doc = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"{path}: not valid TOML ({exc})") from exc
    cameras = []
    for section, entry in doc.items():
        if section == "metadata" or not isinstance(entry, dict):
            continue
        name = str(entry.get("name", section))
        missing = [
            f
            for f in ("size", "matrix", "distortions", "rotation", "translation")
            if f not in entry
        ]
        if missing:
            raise CalibrationError(f"{path}: camera {name!r} [{section}]: missing {missing}")
        if entry.get("fisheye", False):
            raise CalibrationError(f"{path}: camera {name!r}: fisheye models are not supported")
        rvec = field_array(entry["rotation"], (3,), name, "rotation")
        tvec = field_array(entry["translation"], (3,), name, "translation") * translation_to_m
        try:
            cam = Camera(
                name,
                entry["matrix"],
                entry["distortions"],
                np.round(np.asarray(entry["size"], dtype=float)),
                cv2.Rodrigues(rvec)[0],
                tvec,
            )
        except CalibrationError as exc:
            raise CalibrationError(f"{path}: {exc}") from exc
        cameras.append(to_world(cam, _ZUP_TO_YUP) if source_up == "z" else cam)
    if not cameras:
        raise CalibrationError(f"{path}: no camera sections found")
    return unique_cameras(cameras, str(path))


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
