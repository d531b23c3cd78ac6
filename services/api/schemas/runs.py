from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import Field

from services.api.schemas.common import PublicModel
from services.api.schemas.run_overrides import run_overrides_model
from services.db.enums import RunStatus, StepName, StepStatus

#: Generated from pipeline.config.RunConfig (services.api.schemas.run_overrides).
RunOverrides = run_overrides_model()


class StepPublic(PublicModel):
    name: StepName
    status: StepStatus
    progress_pct: float
    seconds: float | None
    attempts: int
    error_type: str | None
    error_message: str | None
    updated_at: datetime


class RunPublic(PublicModel):
    id: int
    trial_id: int
    batch_id: int | None
    status: RunStatus
    pipeline_version: str
    model_versions: dict[str, Any]
    settings: dict[str, Any]
    settings_hash: str
    worker: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error_type: str | None
    error_message: str | None
    steps: list[StepPublic]


class RunQueued(RunPublic):
    task_id: str = Field(description="the queue's id for the task")
