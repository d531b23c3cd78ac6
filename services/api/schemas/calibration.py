"""The calibration document as the API takes it, strictly: every field typed and bounded,
nothing else allowed. `services.api.calibration_check.validate_calibration` then checks what a
schema cannot say (R is a rotation, camera names are unique) with pipeline.camera.

Camera names become file and folder names (uploads, pose outputs): a letter or digit, then
up to 63 letters, digits, `_`, `-` or `.`, so never `../x` or `a/b`.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from pipeline.camera import DIST_COUNTS
from services.api.schemas.common import INTEGRAL, Number

MAX_CAMERAS = 64
CAMERA_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$"
MAX_IMAGE_SIDE_PX = 16384
#: Focal lengths and principal points, in pixels.
MAX_PIXELS = 1e6
#: Camera positions, in metres from the world origin.
MAX_TRANSLATION_M = 1000.0

CameraName = Annotated[
    str,
    Field(
        pattern=CAMERA_NAME_PATTERN,
        description="1-64 letters, digits, `_`, `-` or `.`, starting with a letter or digit",
    ),
]
Pixels = Annotated[Number, Field(ge=-MAX_PIXELS, le=MAX_PIXELS)]
Focal = Annotated[Number, Field(gt=0, le=MAX_PIXELS)]
Zero = Annotated[Number, Field(ge=0, le=0)]
One = Annotated[Number, Field(ge=1, le=1)]
Coefficient = Annotated[Number, Field(ge=-1e4, le=1e4)]
Unit = Annotated[Number, Field(ge=-1.0, le=1.0)]
Metres = Annotated[Number, Field(ge=-MAX_TRANSLATION_M, le=MAX_TRANSLATION_M)]
Side = Annotated[int, Field(strict=True, ge=1, le=MAX_IMAGE_SIDE_PX), INTEGRAL]
Rotation = tuple[tuple[Unit, Unit, Unit], tuple[Unit, Unit, Unit], tuple[Unit, Unit, Unit]]


class CameraDoc(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: CameraName
    image_size: tuple[Side, Side] = Field(description="[width, height] in pixels")
    K: tuple[tuple[Focal, Pixels, Pixels], tuple[Zero, Focal, Pixels], tuple[Zero, Zero, One]] = (
        Field(description="[[fx, s, cx], [0, fy, cy], [0, 0, 1]] in pixels")
    )
    dist: list[Coefficient] = Field(
        min_length=min(DIST_COUNTS),
        max_length=max(DIST_COUNTS),
        description=f"OpenCV's {', '.join(map(str, DIST_COUNTS))} distortion coefficients",
        # The counts between (6, 10, ...) are refused: the spec says so with one length each.
        json_schema_extra={"anyOf": [{"minItems": n, "maxItems": n} for n in DIST_COUNTS]},
    )
    R: Rotation = Field(description="3x3 rotation, world -> camera")
    t: tuple[Metres, Metres, Metres] = Field(description="translation, metres")

    @field_validator("dist")
    @classmethod
    def _dist_count(cls, dist: list[float]) -> list[float]:
        if len(dist) not in DIST_COUNTS:
            counts = ", ".join(map(str, DIST_COUNTS))
            raise ValueError(f"needs {counts} OpenCV coefficients, got {len(dist)}")
        return dist


class CalibrationDoc(BaseModel):
    """markerflow calibration JSON (pipeline.camera): Y up, metres."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["markerflow-calibration"]
    version: Literal[1]
    cameras: list[CameraDoc] = Field(min_length=1, max_length=MAX_CAMERAS)
