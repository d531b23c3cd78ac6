"""The uncertainty step (pipeline.uncertainty): a recorded step after IK, so `run_steps.name`
and `artifacts.step` accept "uncertainty". Runs stored before ran without it: their settings
gain `uncertainty.mode` "off" (a retry of one must not add a step it never had) and the
`calibration` section as they ran (no refinement), and their settings_hash is recomputed.
`runs.trust` holds the step's summary (per-DOF intervals and the trust flags), served with
the run.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-25
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import context, op
from sqlalchemy.dialects import postgresql

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BEFORE = ("pose", "sync", "triangulation", "filtering", "enhancement", "scaling", "ik")
AFTER = (*BEFORE, "uncertainty")
COLUMNS = (("run_steps", "name"), ("artifacts", "step"))
#: The sections new at this revision, as every earlier run ran: UncertaintyConfig off, and
#: CalibrationConfig (no refinement, its default).
ADDED: dict[str, dict[str, Any]] = {
    "uncertainty": {
        "mode": "off",
        "samples": 4,
        "ik_budget": 0.6,
        "poorly_observed_deg": 5.0,
        "seed": 0,
    },
    "calibration": {
        "refine": "off",
        "trigger_ratio": 1.5,
        "move": "outliers",
        "max_views": 5000,
        "loss_px": 3.0,
        "prior_mm": 20.0,
        "prior_deg": 1.0,
    },
}
RUNS = sa.table(
    "runs", sa.column("id", sa.Integer), sa.column("settings", sa.JSON), sa.column("settings_hash")
)


def _hash(settings: dict[str, Any]) -> str:
    # services.db.runs.settings_hash as of this revision.
    text = json.dumps(
        settings, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _settings(add: bool) -> None:
    if context.is_offline_mode():
        return  # rows are rewritten only against a live database
    bind = op.get_bind()
    for row in bind.execute(sa.select(RUNS.c.id, RUNS.c.settings)).all():
        settings = row.settings
        if not isinstance(settings, dict) or not all(
            isinstance(v, dict) for v in settings.values()
        ):
            continue  # not the nested shape (a flat run is 0003's to convert)
        if add == ("uncertainty" in settings):
            continue
        new = (
            {**settings, **ADDED} if add else {k: v for k, v in settings.items() if k not in ADDED}
        )
        bind.execute(
            RUNS.update().where(RUNS.c.id == row.id).values(settings=new, settings_hash=_hash(new))
        )


def _enum(values: tuple[str, ...]) -> sa.Enum:
    return sa.Enum(*values, name="step_name", native_enum=False, create_constraint=True, length=32)


def _retype(old: tuple[str, ...], new: tuple[str, ...]) -> None:
    # batch: SQLite changes a CHECK constraint by copying the table; Alembic drops and
    # recreates the Enum's named constraint (ck_<table>_step_name) on both dialects.
    for table, column in COLUMNS:
        with op.batch_alter_table(table) as batch:
            batch.alter_column(
                column, existing_type=_enum(old), type_=_enum(new), existing_nullable=False
            )


def upgrade() -> None:
    _retype(BEFORE, AFTER)
    json_type = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")
    op.add_column("runs", sa.Column("trust", json_type, nullable=True))
    _settings(add=True)


def downgrade() -> None:
    bind = op.get_bind()
    bind.execute(sa.text("DELETE FROM artifacts WHERE step = 'uncertainty'"))
    bind.execute(sa.text("DELETE FROM run_steps WHERE name = 'uncertainty'"))
    _settings(add=False)
    with op.batch_alter_table("runs") as batch:
        batch.drop_column("trust")
    _retype(AFTER, BEFORE)
