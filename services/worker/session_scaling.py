"""The trials a session with no static trial scales on, as `markerflow process` scales them:
the enhanced markers of every dynamic trial of the session being processed, in the session's
order (by trial id). Each such run's scaling step then sees the same frames and scales the
same model, so a trial's kinematics do not depend on whether the CLI or the service ran it,
nor on which of the session's runs got there first.
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession

from services.db.enums import ArtifactKind, RunStatus, TrialKind
from services.db.tables import Artifact, Run, Trial
from services.storage import ArtifactStore
from services.worker.context import RunContext


class TrialsPending(Exception):
    """Another dynamic trial of the session is still on its way to its markers; scaling waits
    for it (retried, like the IK waiting for a static trial)."""

    def __init__(self, trial_name: str, waiting_for: list[str]) -> None:
        super().__init__(
            f"trial {trial_name!r}: scaling waits for the markers of {', '.join(waiting_for)} "
            "(the session has no static trial, so it scales on all its dynamic trials)"
        )


def _markers_key(db: DbSession, run_id: int) -> str | None:
    return db.scalar(
        select(Artifact.storage_key).where(
            Artifact.run_id == run_id, Artifact.kind == ArtifactKind.MARKERS_TRC
        )
    )


def session_scaling_trials(
    db: DbSession, store: ArtifactStore, ctx: RunContext
) -> tuple[tuple[str, Path], ...]:
    """``(trial name, markers.trc)`` of the session's dynamic trials that have a run (this
    run, for its own trial; the current run for the others). A run that failed before its
    markers is left out, as `markerflow process` leaves out a trial that failed. Raises
    TrialsPending while one of them is still queued or running without its markers."""
    trials = db.scalars(
        select(Trial)
        .where(Trial.session_id == ctx.session_id, Trial.kind == TrialKind.DYNAMIC)
        .order_by(Trial.id)
    )
    found: list[tuple[str, Path]] = []
    pending: list[str] = []
    for trial in trials:
        run_id = ctx.run_id if trial.id == ctx.trial_id else trial.current_run_id
        run = db.get(Run, run_id) if run_id is not None else None
        if run is None:
            continue  # never processed: not part of this processing of the session
        key = _markers_key(db, run.id)
        if key is not None and store.exists(key):
            found.append((trial.name, store.path_for(key)))
        elif run.status in (RunStatus.QUEUED, RunStatus.RUNNING):
            pending.append(f"{trial.name!r} (run {run.id})")
    if pending:
        raise TrialsPending(ctx.trial_name, pending)
    return tuple(found)
