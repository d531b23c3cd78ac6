"""Cameras: the pinhole-plus-distortion model and markerflow's calibration JSON.

World frame: Y up, metres (OpenSim's). A camera maps a world point ``X`` to camera
coordinates ``R @ X + t`` (x right, y down, z forward), then to pixels with OpenCV's
distortion model (``K``, ``dist``).

markerflow calibration JSON (``save_cameras`` / ``load_cameras``)::

    {"format": "markerflow-calibration", "version": 1,
     "cameras": [{"name": "cam1",
                  "image_size": [w, h],                     # pixels
                  "K": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],  # pixels
                  "dist": [k1, k2, p1, p2, k3],             # OpenCV's 4, 5, 8, 12 or 14
                  "R": [[...], [...], [...]],               # 3x3, world -> camera
                  "t": [tx, ty, tz]}]}                      # metres
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.errors import CalibrationError, InputShapeError
from pipeline.io.atomic import write_text_atomic

FORMAT_NAME = "markerflow-calibration"
FORMAT_VERSION = 1

#: The distortion vector lengths OpenCV accepts: (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4
#: [, tx, ty]]]]). Pose2Sim writes 4, OpenCV's calibrateCamera 5, its rational model 8.
DIST_COUNTS = (4, 5, 8, 12, 14)

#: cv2.undistortPoints runs a fixed 5 iterations by default (sub-pixel error at the corners
#: of a distorted image); iterate to convergence instead.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def field_array(value: Any, shape: tuple[int, ...], camera: str, field: str) -> np.ndarray:
    """``value`` as a read-only finite float array of ``shape``; errors name camera and field."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationError(f"camera {camera!r}: field {field!r} is not numeric") from None
    if arr.shape != shape:
        raise CalibrationError(
            f"camera {camera!r}: field {field!r} must have shape {shape}, got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise CalibrationError(f"camera {camera!r}: field {field!r} contains NaN or inf")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera. ``K`` (3, 3) px; ``dist`` OpenCV's 4, 5, 8, 12 or 14 coefficients;
    ``image_size`` (w, h) px; ``R`` (3, 3) world -> camera; ``t`` (3,) metres."""

    name: str
    K: np.ndarray
    dist: np.ndarray
    image_size: tuple[int, int]
    R: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        name = self.name
        if not isinstance(name, str) or not name:
            raise CalibrationError(f"camera name must be a non-empty string, got {name!r}")
        K = field_array(self.K, (3, 3), name, "K")
        if not (K[0, 0] > 0 and K[1, 1] > 0 and K[1, 0] == 0 and np.allclose(K[2], [0, 0, 1])):
            raise CalibrationError(
                f"camera {name!r}: field 'K' must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] "
                f"with fx, fy > 0, got {K.tolist()}"
            )
        dist = np.ravel(np.asarray(self.dist, dtype=object))
        if dist.size not in DIST_COUNTS:
            counts = ", ".join(map(str, DIST_COUNTS))
            raise CalibrationError(
                f"camera {name!r}: field 'dist' needs {counts} OpenCV coefficients, got {dist.size}"
            )
        dist = field_array(dist.tolist(), (dist.size,), name, "dist")
        R = field_array(self.R, (3, 3), name, "R")
        if not (np.allclose(R @ R.T, np.eye(3), atol=1e-5) and np.linalg.det(R) > 0):
            raise CalibrationError(f"camera {name!r}: field 'R' is not a rotation matrix")
        t = field_array(np.ravel(np.asarray(self.t, dtype=object)).tolist(), (3,), name, "t")
        size = field_array(self.image_size, (2,), name, "image_size")
        if np.any(size < 1) or np.any(size != np.round(size)):
            raise CalibrationError(
                f"camera {name!r}: field 'image_size' must be two positive integers [w, h]"
            )
        for field, value in (("K", K), ("dist", dist), ("R", R), ("t", t)):
            object.__setattr__(self, field, value)
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))

    @property
    def projection_matrix(self) -> np.ndarray:
        """``(3, 4)`` ``K @ [R | t]``; maps world points to *undistorted* pixels."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def centre_m(self) -> np.ndarray:
        """``(3,)`` the optical centre in the world frame, metres."""
        return -self.R.T @ self.t

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """World points ``(N, 3)`` m -> distorted pixels ``(N, 2)``.

        NaN rows, and points on or behind the camera plane, give NaN.
        """
        pts = np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputShapeError(f"{self.name}: points must be (N, 3), got {pts.shape}")
        out = np.full((len(pts), 2), np.nan)
        ok = np.all(np.isfinite(pts), axis=1)
        ok[ok] = (pts[ok] @ self.R[2] + self.t[2]) > 0
        if ok.any():
            rvec = cv2.Rodrigues(self.R)[0]
            uv = cv2.projectPoints(pts[ok], rvec, self.t, self.K, self.dist)[0]
            out[ok] = uv.reshape(-1, 2)
        return out

    def undistort_points(self, points_px: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(N, 2)`` -> undistorted pixels ``(N, 2)``, same ``K``; NaN stays."""
        pts = np.asarray(points_px, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise InputShapeError(f"{self.name}: pixel points must be (N, 2), got {pts.shape}")
        out = np.full(pts.shape, np.nan)
        ok = np.all(np.isfinite(pts), axis=1)
        if ok.any():
            src = pts[ok].reshape(-1, 1, 2)
            und = cv2.undistortPoints(
                src, self.K, self.dist, P=self.K, criteria=_UNDISTORT_CRITERIA
            )
            out[ok] = und.reshape(-1, 2)
        return out

    def with_extrinsics(self, R: np.ndarray, t_m: np.ndarray) -> Camera:
        return replace(self, R=R, t=t_m)


def to_world(camera: Camera, world_from_old: np.ndarray) -> Camera:
    """Re-express a camera in a new world frame, ``p_new = world_from_old @ p_old``."""
    return camera.with_extrinsics(camera.R @ world_from_old.T, camera.t)


def unique_cameras(cameras: list[Camera], source: str) -> list[Camera]:
    """``cameras`` unchanged; CalibrationError naming ``source`` if two share a name."""
    names = [c.name for c in cameras]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise CalibrationError(f"{source}: duplicate camera name(s) {dupes}")
    return cameras


# --- files -------------------------------------------------------------------------------


def cameras_to_dict(cameras: Sequence[Camera]) -> dict[str, Any]:
    """The JSON-ready markerflow calibration document (schema in the module docstring)."""
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "cameras": [
            {
                "name": c.name,
                "image_size": list(c.image_size),
                "K": c.K.tolist(),
                "dist": c.dist.tolist(),
                "R": c.R.tolist(),
                "t": c.t.tolist(),
            }
            for c in cameras
        ],
    }


def cameras_from_dict(doc: Mapping[str, Any], source: str = "calibration") -> list[Camera]:
    """Parse a markerflow calibration document; errors name ``source``, the camera and field."""
    if not isinstance(doc, Mapping) or doc.get("format") != FORMAT_NAME:
        raise CalibrationError(
            f"{source}: not a markerflow calibration (format != {FORMAT_NAME!r})"
        )
    if doc.get("version") != FORMAT_VERSION:
        raise CalibrationError(
            f"{source}: calibration version {doc.get('version')!r} is not supported "
            f"(this markerflow reads version {FORMAT_VERSION})"
        )
    entries = doc.get("cameras")
    if not isinstance(entries, list) or not entries:
        raise CalibrationError(f"{source}: 'cameras' must be a non-empty list")
    cameras = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, Mapping):
            raise CalibrationError(f"{source}: camera #{i} is not an object")
        name = entry.get("name", f"#{i}")
        missing = [f for f in ("name", "image_size", "K", "dist", "R", "t") if f not in entry]
        if missing:
            raise CalibrationError(f"{source}: camera {name!r}: missing field(s) {missing}")
        try:
            cameras.append(
                Camera(name, entry["K"], entry["dist"], entry["image_size"], entry["R"], entry["t"])
            )
        except CalibrationError as exc:
            raise CalibrationError(f"{source}: {exc}") from exc
    return unique_cameras(cameras, source)


def save_cameras(path: str | Path, cameras: Sequence[Camera]) -> None:
    """Write markerflow calibration JSON; written to a temporary name, then renamed into place."""
    path = Path(path)
    text = json.dumps(cameras_to_dict(unique_cameras(list(cameras), str(path))), indent=2)
    write_text_atomic(path, text)


def load_cameras(path: str | Path) -> list[Camera]:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise CalibrationError(f"{path}: not valid JSON ({exc})") from exc
    return cameras_from_dict(doc, str(path))
