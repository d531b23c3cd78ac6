"""Initial schema: users, tokens, subjects, sessions, trials, uploads, runs, steps,
artifacts, batches.

Types are spelled out here rather than imported from services.db, so this revision keeps
describing the same schema when the models change later.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

STEP_NAMES = ("pose", "sync", "triangulation", "filtering", "enhancement", "scaling", "ik")


def _json() -> sa.types.TypeEngine:
    return sa.JSON().with_variant(postgresql.JSONB(), "postgresql")


def _ts() -> sa.DateTime:
    return sa.DateTime(timezone=True)


def _enum(name: str, *values: str, constrained: bool = True) -> sa.Enum:
    return sa.Enum(*values, name=name, native_enum=False, create_constraint=constrained, length=32)


def _id() -> sa.Column:
    return sa.Column("id", sa.Integer(), nullable=False)


def _fk(column: str, target: str, ondelete: str, table: str) -> sa.ForeignKeyConstraint:
    return sa.ForeignKeyConstraint(
        [column],
        [f"{target}.id"],
        name=f"fk_{table}_{column}_{target}",
        ondelete=ondelete,
    )


CURRENT_RUN_FK = "fk_trials_current_run_id_runs"


def upgrade() -> None:
    # trials.current_run_id and runs.trial_id point at each other. SQLite accepts a
    # reference to a table that does not exist yet; PostgreSQL gets the key added after.
    sqlite = op.get_bind().dialect.name == "sqlite"

    op.create_table(
        "users",
        _id(),
        sa.Column("email", sa.String(320), nullable=False),
        sa.Column("is_admin", sa.Boolean(), nullable=False),
        sa.Column("created_at", _ts(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_users"),
        sa.UniqueConstraint("email", name="uq_users_email"),
    )

    op.create_table(
        "api_tokens",
        _id(),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(100), nullable=False),
        sa.Column("token_hash", sa.String(64), nullable=False),
        sa.Column("prefix", sa.String(8), nullable=False),
        sa.Column("created_at", _ts(), nullable=False),
        sa.Column("last_used_at", _ts(), nullable=True),
        sa.Column("revoked_at", _ts(), nullable=True),
        _fk("user_id", "users", "CASCADE", "api_tokens"),
        sa.PrimaryKeyConstraint("id", name="pk_api_tokens"),
        sa.UniqueConstraint("token_hash", name="uq_api_tokens_token_hash"),
    )
    op.create_index("ix_api_tokens_user_id", "api_tokens", ["user_id"])
    op.create_index("ix_api_tokens_prefix", "api_tokens", ["prefix"])

    op.create_table(
        "subjects",
        _id(),
        sa.Column("owner_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("height_m", sa.Float(), nullable=False),
        sa.Column("mass_kg", sa.Float(), nullable=False),
        sa.Column("sex", _enum("sex", "female", "male", "other"), nullable=True),
        sa.Column("notes", sa.Text(), nullable=False),
        sa.Column("created_at", _ts(), nullable=False),
        _fk("owner_id", "users", "CASCADE", "subjects"),
        sa.PrimaryKeyConstraint("id", name="pk_subjects"),
    )
    op.create_index("ix_subjects_owner_id_created_at", "subjects", ["owner_id", "created_at"])

    op.create_table(
        "sessions",
        _id(),
        sa.Column("owner_id", sa.Integer(), nullable=False),
        sa.Column("subject_id", sa.Integer(), nullable=False),
        sa.Column("calibration", _json(), nullable=True),
        sa.Column("created_at", _ts(), nullable=False),
        sa.Column("updated_at", _ts(), nullable=False),
        _fk("owner_id", "users", "CASCADE", "sessions"),
        _fk("subject_id", "subjects", "RESTRICT", "sessions"),
        sa.PrimaryKeyConstraint("id", name="pk_sessions"),
    )
    op.create_index("ix_sessions_owner_id_created_at", "sessions", ["owner_id", "created_at"])
    op.create_index("ix_sessions_subject_id", "sessions", ["subject_id"])

    op.create_table(
        "trials",
        _id(),
        sa.Column("session_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("kind", _enum("trial_kind", "static", "dynamic"), nullable=False),
        sa.Column(
            "status",
            _enum("trial_status", "created", "uploaded", "queued", "processing", "done", "failed"),
            nullable=False,
        ),
        sa.Column("current_run_id", sa.Integer(), nullable=True),
        sa.Column("created_at", _ts(), nullable=False),
        _fk("session_id", "sessions", "CASCADE", "trials"),
        *([_fk("current_run_id", "runs", "SET NULL", "trials")] if sqlite else []),
        sa.PrimaryKeyConstraint("id", name="pk_trials"),
    )
    op.create_index("ix_trials_session_id", "trials", ["session_id"])
    op.create_index("ix_trials_current_run_id", "trials", ["current_run_id"])
    op.create_index("ix_trials_status_created_at", "trials", ["status", "created_at"])

    op.create_table(
        "uploads",
        _id(),
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("camera", sa.String(64), nullable=False),
        sa.Column("kind", _enum("upload_kind", "video", "keypoints"), nullable=False),
        sa.Column("filename", sa.String(255), nullable=False),
        sa.Column("storage_key", sa.String(512), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("fps", sa.Float(), nullable=True),
        sa.Column("frame_count", sa.Integer(), nullable=True),
        sa.Column("width", sa.Integer(), nullable=True),
        sa.Column("height", sa.Integer(), nullable=True),
        sa.Column("created_at", _ts(), nullable=False),
        _fk("trial_id", "trials", "CASCADE", "uploads"),
        sa.PrimaryKeyConstraint("id", name="pk_uploads"),
        sa.UniqueConstraint("trial_id", "camera", name="uq_uploads_trial_id_camera"),
    )
    op.create_index("ix_uploads_trial_id", "uploads", ["trial_id"])

    op.create_table(
        "batches",
        _id(),
        sa.Column("owner_id", sa.Integer(), nullable=False),
        sa.Column("filter", _json(), nullable=False),
        sa.Column("settings", _json(), nullable=False),
        sa.Column("created_at", _ts(), nullable=False),
        _fk("owner_id", "users", "CASCADE", "batches"),
        sa.PrimaryKeyConstraint("id", name="pk_batches"),
    )
    op.create_index("ix_batches_owner_id", "batches", ["owner_id"])

    op.create_table(
        "runs",
        _id(),
        sa.Column("trial_id", sa.Integer(), nullable=False),
        sa.Column("batch_id", sa.Integer(), nullable=True),
        sa.Column("pipeline_version", sa.String(64), nullable=False),
        sa.Column("model_versions", _json(), nullable=False),
        sa.Column("settings", _json(), nullable=False),
        sa.Column("settings_hash", sa.String(64), nullable=False),
        sa.Column(
            "status", _enum("run_status", "queued", "running", "done", "failed"), nullable=False
        ),
        sa.Column("worker", sa.String(255), nullable=True),
        sa.Column("created_at", _ts(), nullable=False),
        sa.Column("started_at", _ts(), nullable=True),
        sa.Column("finished_at", _ts(), nullable=True),
        sa.Column("error_type", sa.String(100), nullable=True),
        sa.Column("error_message", sa.Text(), nullable=True),
        _fk("trial_id", "trials", "CASCADE", "runs"),
        _fk("batch_id", "batches", "SET NULL", "runs"),
        sa.PrimaryKeyConstraint("id", name="pk_runs"),
    )
    op.create_index("ix_runs_trial_id", "runs", ["trial_id"])
    op.create_index("ix_runs_batch_id", "runs", ["batch_id"])
    op.create_index("ix_runs_settings_hash", "runs", ["settings_hash"])
    op.create_index("ix_runs_status_created_at", "runs", ["status", "created_at"])

    if not sqlite:
        op.create_foreign_key(
            CURRENT_RUN_FK, "trials", "runs", ["current_run_id"], ["id"], ondelete="SET NULL"
        )

    op.create_table(
        "run_steps",
        _id(),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("name", _enum("step_name", *STEP_NAMES), nullable=False),
        sa.Column(
            "status",
            _enum("step_status", "pending", "running", "done", "failed"),
            nullable=False,
        ),
        sa.Column("progress_pct", sa.Float(), nullable=False),
        sa.Column("seconds", sa.Float(), nullable=True),
        sa.Column("error_type", sa.String(100), nullable=True),
        sa.Column("error_message", sa.Text(), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("updated_at", _ts(), nullable=False),
        _fk("run_id", "runs", "CASCADE", "run_steps"),
        sa.PrimaryKeyConstraint("id", name="pk_run_steps"),
        sa.UniqueConstraint("run_id", "name", name="uq_run_steps_run_id_name"),
    )
    op.create_index("ix_run_steps_run_id", "run_steps", ["run_id"])

    op.create_table(
        "artifacts",
        _id(),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("step", _enum("step_name", *STEP_NAMES), nullable=False),
        # Open set of kinds: no CHECK constraint, so a new kind needs no migration.
        sa.Column(
            "kind",
            _enum(
                "artifact_kind",
                "keypoints_2d",
                "keypoints_trc",
                "markers_trc",
                "kinematics_mot",
                "scaled_osim",
                "report_json",
                "ik_errors",
                constrained=False,
            ),
            nullable=False,
        ),
        sa.Column("storage_key", sa.String(512), nullable=False),
        sa.Column("size_bytes", sa.BigInteger(), nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("created_at", _ts(), nullable=False),
        _fk("run_id", "runs", "CASCADE", "artifacts"),
        sa.PrimaryKeyConstraint("id", name="pk_artifacts"),
        sa.UniqueConstraint(
            "run_id", "kind", "storage_key", name="uq_artifacts_run_id_kind_storage_key"
        ),
    )
    op.create_index("ix_artifacts_run_id", "artifacts", ["run_id"])


def downgrade() -> None:
    if op.get_bind().dialect.name != "sqlite":
        op.drop_constraint(CURRENT_RUN_FK, "trials", type_="foreignkey")
    # Children before parents; indexes go with their tables.
    for table in (
        "artifacts",
        "run_steps",
        "runs",
        "batches",
        "uploads",
        "trials",
        "sessions",
        "subjects",
        "api_tokens",
        "users",
    ):
        op.drop_table(table)
