"""Run.settings holds the whole run config, nested (pipeline.config.RunConfig.to_dict()), not
the four flat keys `enhancer`, `filter_cutoff_hz`, `cameras`, `pose`; batches store their
overrides nested the same way. settings_hash is recomputed from the whole config.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-19
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Sequence
from typing import Any

import sqlalchemy as sa
from alembic import context, op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: The flat keys and where each one lives in the nested config.
FLAT = {
    "enhancer": ("enhancer", "model"),
    "filter_cutoff_hz": ("filter", "cutoff_hz"),
    "cameras": ("selection", "cameras"),
    "pose": ("pose", "model"),
}
#: RunConfig's defaults at this revision, frozen here: what a flat run used for every setting
#: it did not store (a later change of a default must not rewrite old runs).
DEFAULTS: dict[str, Any] = {
    "pose": {"model": "auto"},
    "selection": {"cameras": []},
    "sync": {
        "max_lag_frames": 60,
        "method": "auto",
        "coarse_step_frames": 4,
        "coarse_frames": 40,
        "coarse_keypoints": 10,
        "coarse_tolerance": 1.5,
        "max_candidates": 3,
        "clear_margin": 1.1,
        "min_confidence": 0.3,
        "min_overlap_frames": 30,
        "min_peak_correlation": 0.3,
        "min_peak_margin": 0.05,
        "min_motion": 0.001,
    },
    "triangulation": {
        "min_confidence": 0.2,
        "max_reproj_px": 15.0,
        "views": {
            "error_multiple": 3.0,
            "outlier_ratio": 1.5,
            "max_flagged_gap_s": 0.2,
            "fix_left_right": True,
            "left_right": {"min_gain": 2.0, "min_gain_px": 1.0, "passes": None},
        },
    },
    "filter": {"cutoff_hz": 12.0, "order": 4, "max_gap_s": 0.2, "method": "pchip"},
    "enhancer": {
        "model": "opencap-v0.3",
        "max_gap_s": 0.2,
        "min_valid_frames": 10,
        "intra_op_threads": 1,
    },
    "scaling": {
        "min_factor": 0.5,
        "max_factor": 1.6,
        "max_left_right_mismatch": 0.2,
        "max_height_mismatch": 0.2,
        "static_window": {
            "window_s": 1.0,
            "min_window_s": 0.5,
            "window_step_s": 0.1,
            "start_threshold_mm": 3.0,
            "threshold_step_mm": 1.0,
            "max_threshold_mm": 15.0,
            "min_marker_fraction": 0.8,
            "min_frames": 5,
            "smoothing_cutoff_hz": 1.0,
        },
        "match_static_pose": True,
        "static_pose_ik": True,
        "opensim_log_level": "info",
    },
    "ik": {
        "accuracy": 1e-07,
        "trim_model": True,
        "unclamp": True,
        "task_weights": [["L5_S1_Flex_Ext", 0.0]],
        "min_markers_per_frame": 1,
        "opensim_log_level": "info",
    },
}

RUNS = sa.table(
    "runs", sa.column("id", sa.Integer), sa.column("settings", sa.JSON), sa.column("settings_hash")
)
BATCHES = sa.table("batches", sa.column("id", sa.Integer), sa.column("settings", sa.JSON))


def _hash(settings: dict[str, Any]) -> str:
    # services.db.runs.settings_hash as of this revision.
    text = json.dumps(
        settings, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _is_flat(settings: Any) -> bool:
    return (
        isinstance(settings, dict)
        and set(settings) <= set(FLAT)
        and not any(isinstance(v, dict) for v in settings.values())
    )


def _is_nested(settings: Any) -> bool:
    return (
        isinstance(settings, dict)
        and set(settings) <= set(DEFAULTS)
        and all(isinstance(v, dict) for v in settings.values())
    )


def _nest(flat: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, (head, leaf) in FLAT.items():
        if key in flat:
            out.setdefault(head, {})[leaf] = flat[key]
    return out


def _flatten(nested: dict[str, Any]) -> dict[str, Any]:
    return {
        key: nested[head][leaf]
        for key, (head, leaf) in FLAT.items()
        if leaf in nested.get(head, {})
    }


def _convert(to_new: bool) -> None:
    if context.is_offline_mode():
        return  # rows are rewritten only against a live database
    bind = op.get_bind()
    for row in bind.execute(sa.select(RUNS.c.id, RUNS.c.settings)).all():
        settings = row.settings
        if to_new and _is_flat(settings):
            new = _nest(settings, DEFAULTS)
        elif not to_new and _is_nested(settings):
            new = _flatten(settings)
        else:
            continue  # already converted, or a shape this revision does not know
        bind.execute(
            RUNS.update().where(RUNS.c.id == row.id).values(settings=new, settings_hash=_hash(new))
        )
    for row in bind.execute(sa.select(BATCHES.c.id, BATCHES.c.settings)).all():
        settings = row.settings
        if to_new and _is_flat(settings) and settings:
            new = _nest(settings, {})
        elif not to_new and _is_nested(settings) and settings:
            new = _flatten(settings)
        else:
            continue
        bind.execute(BATCHES.update().where(BATCHES.c.id == row.id).values(settings=new))


def upgrade() -> None:
    _convert(to_new=True)


def downgrade() -> None:
    # The flat shape has no place for the other settings: they are dropped (they were the
    # defaults for every run made before this revision).
    _convert(to_new=False)
