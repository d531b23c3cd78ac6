"""The tables. Ownership runs user -> subject/session -> trial -> upload/run -> step/artifact.

Deleting a parent deletes its children in the database (ON DELETE CASCADE), except a
subject, which cannot be deleted while sessions still point at it.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    BigInteger,
    Float,
    ForeignKey,
    Index,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from services.db.base import Base, str_enum, utcnow
from services.db.enums import (
    ArtifactKind,
    RunStatus,
    Sex,
    StepName,
    StepStatus,
    TrialKind,
    TrialStatus,
    UploadKind,
)

SHA256_HEX = 64


class User(Base):
    __tablename__ = "users"

    id: Mapped[int] = mapped_column(primary_key=True)
    email: Mapped[str] = mapped_column(String(320), unique=True)
    is_admin: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ApiToken(Base):
    """A bearer token; only its sha256 is kept, the plaintext is shown once at creation."""

    __tablename__ = "api_tokens"

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(100))
    token_hash: Mapped[str] = mapped_column(String(SHA256_HEX), unique=True)
    prefix: Mapped[str] = mapped_column(String(8), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_used_at: Mapped[datetime | None]
    revoked_at: Mapped[datetime | None]

    user: Mapped[User] = relationship(lazy="joined")


class Subject(Base):
    __tablename__ = "subjects"

    id: Mapped[int] = mapped_column(primary_key=True)
    # Indexed by (owner_id, created_at) below, which also serves the foreign key.
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"))
    # A display name or a pseudonymous study code.
    name: Mapped[str] = mapped_column(String(200))
    # None: estimated by each run from its keypoints (pipeline.subject_height).
    height_m: Mapped[float | None] = mapped_column(Float)
    mass_kg: Mapped[float] = mapped_column(Float)
    sex: Mapped[Sex | None] = mapped_column(str_enum(Sex, "sex"))
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (Index("ix_subjects_owner_id_created_at", "owner_id", "created_at"),)


class CaptureSession(Base):
    """A capture session (named to keep it apart from a database session)."""

    __tablename__ = "sessions"

    id: Mapped[int] = mapped_column(primary_key=True)
    # Indexed by (owner_id, created_at) below, which also serves the foreign key.
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"))
    subject_id: Mapped[int] = mapped_column(
        ForeignKey("subjects.id", ondelete="RESTRICT"), index=True
    )
    # Camera intrinsics/extrinsics as pipeline.calibration.checkerboard makes them; None until
    # calibrated.
    calibration: Mapped[dict[str, Any] | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)

    subject: Mapped[Subject] = relationship()

    __table_args__ = (Index("ix_sessions_owner_id_created_at", "owner_id", "created_at"),)


class Trial(Base):
    __tablename__ = "trials"

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("sessions.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    kind: Mapped[TrialKind] = mapped_column(str_enum(TrialKind, "trial_kind"))
    # Change only through services.db.capture.set_trial_status, which checks the transition.
    status: Mapped[TrialStatus] = mapped_column(
        str_enum(TrialStatus, "trial_status"), default=TrialStatus.CREATED
    )
    # Circular with runs.trial_id, so the constraint is added after both tables exist.
    current_run_id: Mapped[int | None] = mapped_column(
        ForeignKey("runs.id", ondelete="SET NULL", use_alter=True), index=True
    )
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    session: Mapped[CaptureSession] = relationship()
    current_run: Mapped[Run | None] = relationship(foreign_keys=[current_run_id], post_update=True)

    __table_args__ = (Index("ix_trials_status_created_at", "status", "created_at"),)

    @property
    def trust(self) -> dict[str, Any] | None:
        """The current run's trust summary (Run.trust), if it has one."""
        return self.current_run.trust if self.current_run is not None else None


class Upload(Base):
    """One camera's input for a trial. `filename` is the client's, kept only as metadata."""

    __tablename__ = "uploads"

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    camera: Mapped[str] = mapped_column(String(64))
    kind: Mapped[UploadKind] = mapped_column(str_enum(UploadKind, "upload_kind"))
    filename: Mapped[str] = mapped_column(String(255))
    storage_key: Mapped[str] = mapped_column(String(512))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(SHA256_HEX))
    # Probed from the video; None for keypoint uploads or when the probe could not tell.
    fps: Mapped[float | None] = mapped_column(Float)
    frame_count: Mapped[int | None]
    width: Mapped[int | None]
    height: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    __table_args__ = (UniqueConstraint("trial_id", "camera"),)


class Batch(Base):
    """A set of runs launched together; its progress is counted from the runs."""

    __tablename__ = "batches"

    id: Mapped[int] = mapped_column(primary_key=True)
    owner_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    filter: Mapped[dict[str, Any]]
    settings: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Run(Base):
    """One execution of the pipeline over a trial, with everything needed to reproduce it."""

    __tablename__ = "runs"

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    batch_id: Mapped[int | None] = mapped_column(
        ForeignKey("batches.id", ondelete="SET NULL"), index=True
    )
    pipeline_version: Mapped[str] = mapped_column(String(64))
    model_versions: Mapped[dict[str, Any]]
    settings: Mapped[dict[str, Any]]
    settings_hash: Mapped[str] = mapped_column(String(SHA256_HEX), index=True)
    status: Mapped[RunStatus] = mapped_column(
        str_enum(RunStatus, "run_status"), default=RunStatus.QUEUED
    )
    worker: Mapped[str | None] = mapped_column(String(255))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]
    error_type: Mapped[str | None] = mapped_column(String(100))
    error_message: Mapped[str | None] = mapped_column(Text)
    #: The uncertainty step's summary (pipeline.uncertainty.flags.trust_summary), once run.
    trust: Mapped[dict[str, Any] | None]

    trial: Mapped[Trial] = relationship(foreign_keys=[trial_id])
    steps: Mapped[list[RunStep]] = relationship(
        back_populates="run",
        order_by="RunStep.id",
        cascade="all, delete-orphan",
        passive_deletes=True,
    )

    __table_args__ = (Index("ix_runs_status_created_at", "status", "created_at"),)


class RunStep(Base):
    __tablename__ = "run_steps"

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    name: Mapped[StepName] = mapped_column(str_enum(StepName, "step_name"))
    status: Mapped[StepStatus] = mapped_column(
        str_enum(StepStatus, "step_status"), default=StepStatus.PENDING
    )
    progress_pct: Mapped[float] = mapped_column(Float, default=0.0)
    seconds: Mapped[float | None] = mapped_column(Float)
    error_type: Mapped[str | None] = mapped_column(String(100))
    error_message: Mapped[str | None] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(default=0)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow, onupdate=utcnow)

    run: Mapped[Run] = relationship(back_populates="steps")

    __table_args__ = (UniqueConstraint("run_id", "name"),)


class Artifact(Base):
    __tablename__ = "artifacts"

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    step: Mapped[StepName] = mapped_column(str_enum(StepName, "step_name"))
    kind: Mapped[ArtifactKind] = mapped_column(
        str_enum(ArtifactKind, "artifact_kind", constrained=False)
    )
    storage_key: Mapped[str] = mapped_column(String(512))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(SHA256_HEX))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)

    # Re-running a step overwrites the same key, so the row is replaced, not duplicated.
    __table_args__ = (UniqueConstraint("run_id", "kind", "storage_key"),)
