from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from services.api.schemas.common import Id, Name, PublicModel
from services.api.schemas.runs import RunTrust
from services.db.enums import TrialKind, TrialStatus


class TrialCreate(BaseModel):
    session_id: Id
    name: Name
    kind: TrialKind


class TrialUpdate(BaseModel):
    name: Name


class TrialPublic(PublicModel):
    id: int
    session_id: int
    name: str
    kind: TrialKind
    status: TrialStatus
    current_run_id: int | None
    created_at: datetime
    trust: RunTrust | None = Field(
        default=None, description="the current run's trust (its per-DOF intervals and flags)"
    )
