from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from services.api.schemas.common import PublicModel, Text
from services.db.enums import Sex


class SubjectBase(BaseModel):
    name: Text = Field(max_length=200, description="display name or pseudonymous study code")
    height_m: float
    mass_kg: float
    sex: Sex | None = None
    notes: Text = ""


class SubjectCreate(SubjectBase):
    pass


class SubjectUpdate(BaseModel):
    name: Text | None = Field(default=None, max_length=200)
    height_m: float | None = None
    mass_kg: float | None = None
    sex: Sex | None = None
    notes: Text | None = None


class SubjectPublic(SubjectBase, PublicModel):
    id: int
    owner_id: int
    created_at: datetime
