"""What the fault scenarios of `markerflow bench faults` share: the scene (a rendered
two-camera static trial, which the stub pose detector finds), trials made and run over HTTP,
and a run's outcome: done in time or lost, and duplicated (more than one run of the trial, or
an artifact stored twice)."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from benchmarks.fault_stack import ServeStack, wait_for
from pipeline.synthetic.sessions import SessionConfig, write_session
from services.client import Client
from services.db.engine import session_scope
from services.db.tables import Artifact, Run

RUN_TIMEOUT_S = 240.0
CAMERAS = ("cam0", "cam1")


def scene(root: Path) -> Path:
    """Two cameras, 960x540, a 2 s static trial (as tests/e2e's, which the stub detects)."""
    session = root / "session"
    if not (session / "session.json").is_file():
        write_session(
            session,
            SessionConfig(motions=("static",), seed=11, duration_s=2.0, resolution=(960, 540)),
        )
    return session


def calibration(session: Path) -> dict[str, Any]:
    doc = json.loads((session / "session.json").read_text())
    calibration = doc["calibration"]
    return (
        json.loads((session / calibration).read_text())
        if isinstance(calibration, str)
        else calibration
    )


def video(session: Path, camera: str) -> Path:
    doc = json.loads((session / "session.json").read_text())
    return session / doc["trials"][0]["videos"][camera]


def new_trial(api: Client, session: Path, *, upload: bool = True) -> tuple[int, int, int]:
    """(subject, session, trial) ids of a fresh static trial, its videos uploaded."""
    subject = api.create_subject("faults", 1.75, 70.0)
    made = api.create_session(subject["id"], calibration(session))
    trial = api.create_trial(made["id"], "static", "static")
    if upload:
        for camera in CAMERAS:
            api.upload(trial["id"], camera, video(session, camera))
    return subject["id"], made["id"], trial["id"]


def duplicates(stack: ServeStack, trial_id: int) -> int:
    with session_scope(stack.settings.database_url) as db:
        runs = db.scalar(select(func.count()).select_from(Run).where(Run.trial_id == trial_id))
        doubled = db.execute(
            select(Artifact.storage_key)
            .join(Run, Run.id == Artifact.run_id)
            .where(Run.trial_id == trial_id)
            .group_by(Artifact.storage_key)
            .having(func.count() > 1)
        ).all()
    return max(0, (runs or 0) - 1) + len(doubled)


def step(api: Client, run_id: int, name: str) -> dict[str, Any]:
    return next(s for s in api.run(run_id)["steps"] if s["name"] == name)


def finish(api: Client, stack: ServeStack, run_id: int, trial_id: int, t0: float) -> dict:
    try:
        run = api.wait_run(run_id, timeout_s=RUN_TIMEOUT_S)
    except Exception as exc:  # noqa: BLE001 (a timeout is a result here: the run was lost)
        return {"recovery_s": None, "runs_lost": 1, "runs_duplicated": 0, "error": str(exc)}
    done = run["status"] == "done"
    return {
        "recovery_s": round(time.monotonic() - t0, 1) if done else None,
        "runs_lost": 0 if done else 1,
        "runs_duplicated": duplicates(stack, trial_id),
        "pose_attempts": step(api, run_id, "pose")["attempts"],
        "run_status": run["status"],
        "error": run.get("error_message"),
    }


def start_run_and_wait_for_pose(api: Client, session: Path) -> tuple[int, int]:
    _, _, trial_id = new_trial(api, session)
    run_id = api.process_trial(trial_id)["id"]
    wait_for(lambda: step(api, run_id, "pose")["status"] == "running", 120, "the pose step")
    # Just inside the step: with a warm worker the stub pose step of this scene can finish
    # within a second, and a kill after it would find nothing to redeliver.
    time.sleep(0.2)
    return trial_id, run_id
