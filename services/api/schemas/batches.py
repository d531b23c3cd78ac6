from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, StrictBool

from services.api.schemas.common import DateTime, Id, PublicModel, Text
from services.api.schemas.runs import RunOverrides
from services.db.enums import RunStatus

MAX_FILTER_IDS = 1000


class BatchFilter(BaseModel):
    """Trials to run again. Criteria combine with AND; at least one is required."""

    model_config = ConfigDict(extra="forbid")

    session_ids: list[Id] | None = Field(default=None, max_length=MAX_FILTER_IDS)
    trial_ids: list[Id] | None = Field(default=None, max_length=MAX_FILTER_IDS)
    created_after: DateTime | None = Field(
        default=None, description="trial created at/after; timezone-aware"
    )
    created_before: DateTime | None = Field(
        default=None,
        description="trial created before; timezone-aware (before `created_after`: no trial "
        "matches)",
    )
    enhancer: Text | None = Field(
        default=None, max_length=100, description="trials with any run that ran this enhancer"
    )


class BatchCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    filter: BatchFilter
    settings: RunOverrides = Field(default_factory=RunOverrides)
    all_users: StrictBool = Field(
        default=False, description="admins only: match every user's trials"
    )


class BatchPublic(PublicModel):
    id: int
    owner_id: int
    filter: dict[str, Any]
    settings: dict[str, Any]
    created_at: datetime
    run_count: int
    counts: dict[RunStatus, int]


class SkippedTrial(BaseModel):
    trial_id: int
    reason: str


class BatchCreated(BatchPublic):
    skipped: list[SkippedTrial] = Field(description="matched trials that got no run, and why")
