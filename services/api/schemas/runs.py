from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, Field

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


class DofInterval(BaseModel):
    sigma_deg: float = Field(
        description="stated 1-sigma of this DOF's error over the trial (RMSE, deg): the true "
        "RMSE lies within it about 68% of the time on synthetic truth"
    )
    bound95_deg: float = Field(description="the 95% bound of the same (deg)")
    poorly_observed: bool = Field(
        description="1-sigma above the run's uncertainty.poorly_observed_deg"
    )


class TrustFlag(BaseModel):
    reason: Literal["camera", "few_views"]
    message: str = Field(description="what was found and what to do about it")
    camera: str | None = Field(default=None, description="the camera, for reason 'camera'")


class RunTrust(BaseModel):
    """How far to trust the run (the uncertainty step); two runs whose difference lies within
    their intervals are not different."""

    flagged: bool = Field(description="true when any flag was raised")
    flags: list[TrustFlag]
    dofs: dict[str, DofInterval] = Field(description="per rotational DOF of the IK model")
    poorly_observed: list[str] = Field(
        default_factory=list, description="the DOFs whose 1-sigma exceeds the run's bound"
    )
    calibration: str = Field(description="the interval calibration's version")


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
    trust: RunTrust | None = Field(
        default=None, description="null until the uncertainty step ran (or when it is off)"
    )
    steps: list[StepPublic]


class RunQueued(RunPublic):
    task_id: str = Field(description="the queue's id for the task")
