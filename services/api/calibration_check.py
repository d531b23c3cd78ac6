"""Calibration documents as the API accepts them: typed and bounded by
services.api.schemas.calibration, then checked by `pipeline.camera`."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel

from pipeline.camera import cameras_from_dict
from pipeline.errors import CalibrationError, TriangulationError
from pipeline.triangulation.dlt import check_camera_spacing

MAX_CAMERA_NAME = 64  # uploads.camera is VARCHAR(64)


def _has_nul(value: Any) -> bool:
    # PostgreSQL's JSONB refuses \u0000; catch it here rather than as a database error.
    if isinstance(value, str):
        return "\x00" in value
    if isinstance(value, Mapping):
        return any(_has_nul(k) or _has_nul(v) for k, v in value.items())
    if isinstance(value, list):
        return any(_has_nul(v) for v in value)
    return False


def validate_calibration(body: BaseModel | dict[str, Any]) -> dict[str, Any]:
    """The document as stored, if `cameras_from_dict` accepts it and no two cameras stand at
    the same place; CalibrationError (422) naming the camera(s) and field otherwise."""
    doc = body.model_dump(mode="json") if isinstance(body, BaseModel) else body
    cameras = cameras_from_dict(doc, "calibration")
    for camera in cameras:
        if len(camera.name) > MAX_CAMERA_NAME:
            raise CalibrationError(
                f"calibration: camera {camera.name[:20]!r}...: field 'name' is longer than "
                f"{MAX_CAMERA_NAME} characters"
            )
    if _has_nul(doc):
        raise CalibrationError("calibration: a string contains a NUL character")
    try:
        check_camera_spacing(cameras, "calibration")
    except TriangulationError as exc:
        raise CalibrationError(str(exc)) from None
    return doc


def camera_names(calibration: Mapping[str, Any] | None) -> list[str]:
    """The camera names of a stored (already validated) calibration, in document order."""
    if not calibration:
        return []
    return [str(entry["name"]) for entry in calibration.get("cameras", [])]
