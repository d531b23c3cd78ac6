from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field, computed_field

from services.api.calibration import camera_names
from services.api.schemas.common import Id, PublicModel

CALIBRATION_DOC = "markerflow calibration JSON (see pipeline.camera); checked on write"


class SessionCreate(BaseModel):
    subject_id: Id
    calibration: dict[str, Any] | None = Field(default=None, description=CALIBRATION_DOC)


class SessionUpdate(BaseModel):
    calibration: dict[str, Any] = Field(description=CALIBRATION_DOC)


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
