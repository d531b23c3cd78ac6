from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, computed_field

from services.api.calibration_check import camera_names
from services.api.schemas.calibration import CalibrationDoc
from services.api.schemas.common import Id, PublicModel

CALIBRATION_DOC = (
    "markerflow calibration JSON (see pipeline.camera); R must also be a rotation and camera "
    "names unique (422 otherwise)"
)


class SessionCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    subject_id: Id
    calibration: CalibrationDoc | None = Field(default=None, description=CALIBRATION_DOC)


class SessionUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    calibration: CalibrationDoc = Field(description=CALIBRATION_DOC)


class SessionPublic(PublicModel):
    id: int
    owner_id: int
    subject_id: int
    calibration: dict[str, Any] | None
    created_at: datetime
    updated_at: datetime

    @computed_field  # type: ignore[prop-decorator]
    @property
    def cameras(self) -> list[str]:
        return camera_names(self.calibration)
