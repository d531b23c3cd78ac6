from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from services.api.schemas.common import Id, PublicModel, Text
from services.db.enums import TrialKind, TrialStatus


class TrialCreate(BaseModel):
    session_id: Id
    name: Text = Field(max_length=200)
    kind: TrialKind


class TrialUpdate(BaseModel):
    name: Text = Field(max_length=200)


class TrialPublic(PublicModel):
    id: int
    session_id: int
    name: str
    kind: TrialKind
    status: TrialStatus
    current_run_id: int | None
    created_at: datetime
