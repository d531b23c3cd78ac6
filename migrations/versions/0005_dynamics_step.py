"""The dynamics step (pipeline.dynamics): a recorded step after uncertainty, so
`run_steps.name` and `artifacts.step` accept "dynamics". Runs stored before ran without it:
their settings gain the `dynamics` section with `mode` "off" (a retry of one must not add a
step it never had), and their settings_hash is recomputed. Its artifacts (grf_mot, grf_xml,
joint_moments_sto, inverse_dynamics_sto, dynamics_json) are new kinds of the open set: no
constraint to change.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-25
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import context, op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

BEFORE = (
    "pose",
    "sync",
    "triangulation",
    "filtering",
    "enhancement",
    "scaling",
    "ik",
    "uncertainty",
)
AFTER = (*BEFORE, "dynamics")
COLUMNS = (("run_steps", "name"), ("artifacts", "step"))
#: DynamicsConfig as of this revision, off: what every earlier run ran.
SECTION = "dynamics"
ADDED: dict[str, Any] = {
    "mode": "off",
    "window_start_s": "auto",
    "window_end_s": "auto",
    "max_window_s": 2.0,
    "padding_s": 0.1,
    "mesh_intervals": 50,
    "max_iterations": 1000,
    "convergence_tolerance": 0.01,
    "constraint_tolerance": 0.001,
    "coordinate_filter_hz": 12.0,
    "tracking_weight": 10.0,
    "effort_weight": 2.0,
    "reserve_optimal_force_nm": 150.0,
    "residual_optimal_force": 0.0,
    "floor_height_m": "auto",
    "belt_speed_m_s": 0.0,
    "contact_sphere_radius_m": 0.032,
    "contact_stiffness_n_per_m": 1000000.0,
    "contact_dissipation_s_per_m": 2.0,
    "static_friction": 0.8,
    "dynamic_friction": 0.8,
    "viscous_friction": 0.5,
    "transition_velocity_m_s": 0.2,
    "implicit_dynamics": False,
    "solver_threads": 1,
    "welded_joints": [
        "subtalar_r",
        "subtalar_l",
        "mtp_r",
        "mtp_l",
        "radioulnar_r",
        "radioulnar_l",
        "radius_hand_r",
        "radius_hand_l",
        "head_torso",
        "acromial_r",
        "acromial_l",
        "elbow_r",
        "elbow_l",
    ],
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
        if add == (SECTION in settings):
            continue
        if add:
            new = {**settings, SECTION: ADDED}
        else:
            new = {k: v for k, v in settings.items() if k != SECTION}
        bind.execute(
            RUNS.update().where(RUNS.c.id == row.id).values(settings=new, settings_hash=_hash(new))
        )


def _enum(values: tuple[str, ...]) -> sa.Enum:
    return sa.Enum(*values, name="step_name", native_enum=False, create_constraint=True, length=32)


def _retype(old: tuple[str, ...], new: tuple[str, ...]) -> None:
    # batch: SQLite changes a CHECK constraint by copying the table.
    for table, column in COLUMNS:
        with op.batch_alter_table(table) as batch:
            batch.alter_column(
                column, existing_type=_enum(old), type_=_enum(new), existing_nullable=False
            )


def upgrade() -> None:
    _retype(BEFORE, AFTER)
    _settings(add=True)


def downgrade() -> None:
    bind = op.get_bind()
    bind.execute(sa.text("DELETE FROM artifacts WHERE step = 'dynamics'"))
    bind.execute(sa.text("DELETE FROM run_steps WHERE name = 'dynamics'"))
    _settings(add=False)
    _retype(AFTER, BEFORE)
