from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BaseModel, Field

from pipeline.subject_limits import HEIGHT_RANGE_M, MASS_RANGE_KG
from services.api.schemas.common import Name, Number, PublicModel, Text
from services.db.enums import Sex

MAX_NOTES = 10_000

Height = Annotated[Number, Field(ge=HEIGHT_RANGE_M[0], le=HEIGHT_RANGE_M[1], description="m")]
Mass = Annotated[Number, Field(ge=MASS_RANGE_KG[0], le=MASS_RANGE_KG[1], description="kg")]
Notes = Annotated[Text, Field(max_length=MAX_NOTES)]


class SubjectBase(BaseModel):
    name: Name
    height_m: Height | None = Field(
        default=None,
        description="m; null or left out: estimated from each run's keypoints (the report's "
        "enhancement step gives the value used)",
    )
    mass_kg: Mass
    sex: Sex | None = None
    notes: Notes = ""


class SubjectCreate(SubjectBase):
    pass


class SubjectUpdate(BaseModel):
    name: Name | None = None
    height_m: Height | None = None
    mass_kg: Mass | None = None
    sex: Sex | None = None
    notes: Notes | None = None


class SubjectPublic(PublicModel):
    name: str
    height_m: float | None
    mass_kg: float
    sex: Sex | None = None
    notes: str
    id: int
    owner_id: int
    created_at: datetime
