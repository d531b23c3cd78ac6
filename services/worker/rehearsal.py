"""A rehearsal of the tasks' bookkeeping, in the worker's main process before it forks its pool.

A pool process's first run paid 0.1-0.3 s more than the next ones outside its steps' compute:
SQLAlchemy's first use of each ORM statement, loader and flush in the process (building their
cache keys, loading strategies and persistence plans, which are shared by every engine), not
the SQL compilation itself (about a millisecond a statement). Here one static and one dynamic
run go through `tasks.run_step` and `tasks.finalize_run` themselves, each step's compute
replaced by empty output files, on a throwaway SQLite database and store in a temporary folder;
the children inherit what it warmed through fork. Nothing touches the real database or store.
"""

from __future__ import annotations

import logging
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

from sqlalchemy import event
from sqlalchemy.exc import SQLAlchemyError

from pipeline.config import CameraSelection, RunConfig
from pipeline.errors import PipelineError
from pipeline.run.steps import configured_steps, role, steps_for
from pipeline.stage_configs import DEFAULT_ENHANCER
from services.db import accounts, capture, runs, subjects
from services.db.base import Base
from services.db.engine import dispose_engines, get_engine, session_scope
from services.db.enums import RunStatus, StepName, TrialKind, TrialStatus, UploadKind
from services.db.errors import DataError
from services.db.tables import Run
from services.storage import LocalArtifactStore, StorageError, upload_key
from services.worker import tasks
from services.worker.context import RunContext
from services.worker.queues import TaskName, task_name
from services.worker.records import StaticPending, StepNotReady
from services.worker.session_scaling import TrialsPending

log = logging.getLogger(__name__)

CAMERAS = ("cam0", "cam1")
#: Two cameras a few metres in front of the origin: enough for load_run_context to accept.
CALIBRATION: dict[str, Any] = {
    "format": "markerflow-calibration",
    "version": 1,
    "cameras": [
        {
            "name": name,
            "image_size": [1280, 720],
            "K": [[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]],
            "dist": [0.0] * 5,
            "R": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            "t": [x, 0.0, 4.0],
        }
        for name, x in zip(CAMERAS, (-0.5, 0.5), strict=True)
    ],
}
#: What a rehearsal can meet and shrug off: it only warms, a real task will do the real work.
REHEARSAL_ERRORS = (
    SQLAlchemyError,
    DataError,
    StorageError,
    PipelineError,
    StaticPending,
    TrialsPending,
    StepNotReady,
    OSError,
)


class _Task:
    """What run_step reads of its Celery task: the worker's name."""

    class request:  # noqa: N801 (Celery's attribute name)
        hostname = "rehearsal"

    def retry(self, **_: Any) -> Exception:
        return StepNotReady("the rehearsal does not retry")


#: What each step "returns" in a rehearsal: the fields the report's schema types
#: (pipeline.report), so that finalize writes a report that validates, as a real run's does.
_RESULTS: dict[TaskName, dict[str, Any]] = {
    TaskName.POSE: {"frames": 0, "fps": None, "source": "rehearsal", "layout": "body-25"},
    TaskName.TRIANGULATION: {"frames": 0, "fps": 60.0, "first_frame": {}, "sync_method": "none"},
    # run_step records the enhancer the step names
    TaskName.ENHANCEMENT: {"model": DEFAULT_ENHANCER, "version": "rehearsal"},
    TaskName.SCALING: {"scaled_on": {}},
    TaskName.IK: {"frames": 0, "marker_rms_mm": {"mean": 0.0, "max": 0.0}},
    # and the trust the step states: none, as when off
    TaskName.UNCERTAINTY: {"mode": "off"},
}


def _touch_outputs(ctx: RunContext, name: TaskName, camera: str | None, _: Path | None) -> dict:
    for out in tasks.outputs(ctx, name, camera):
        out.path.parent.mkdir(parents=True, exist_ok=True)
        out.path.touch()
    result = dict(_RESULTS.get(name, {}))
    return {**result, "camera": camera} if camera is not None else result


def _seed(url: str, store: LocalArtifactStore) -> list[tuple[int, TrialKind]]:
    """A user's session with a static and a dynamic trial (uploads for both cameras) and a
    queued run each, as the API leaves them."""
    engine = get_engine(url)
    # A scratch file: no commit of the rehearsal needs to wait for the disk.
    event.listen(engine, "connect", lambda conn, _: conn.execute("PRAGMA synchronous=OFF"))
    Base.metadata.create_all(engine)  # the models' schema (test_migrations: = head)
    settings = RunConfig(selection=CameraSelection(CAMERAS)).to_dict()
    run_ids: list[tuple[int, TrialKind]] = []
    with session_scope(url) as db:
        user = accounts.create_user(db, email="rehearsal@example.org")
        subject = subjects.create_subject(
            db, owner_id=user.id, name="rehearsal", height_m=1.7, mass_kg=70.0
        )
        sess = capture.create_session(
            db, owner_id=user.id, subject_id=subject.id, calibration=CALIBRATION
        )
        for kind in (TrialKind.STATIC, TrialKind.DYNAMIC):
            trial = capture.create_trial(db, sess, name=kind.value, kind=kind)
            for cam in CAMERAS:
                key = upload_key(sess.id, trial.id, uuid.uuid4(), UploadKind.KEYPOINTS)
                store.path_for(key).parent.mkdir(parents=True, exist_ok=True)
                store.path_for(key).touch()
                capture.add_upload(
                    db,
                    trial,
                    camera=cam,
                    kind=UploadKind.KEYPOINTS,
                    filename=f"{cam}.npz",
                    storage_key=key,
                    size_bytes=0,
                    sha256="0" * 64,
                )
            run = runs.create_run(
                db,
                trial,
                pipeline_version="rehearsal",
                model_versions={},
                settings=settings,
                steps=[StepName(n) for n in configured_steps(RunConfig.from_dict(settings))],
            )
            capture.set_trial_status(db, trial, TrialStatus.UPLOADED)
            capture.set_trial_status(db, trial, TrialStatus.QUEUED)
            run_ids.append((run.id, kind))
    return run_ids


def _chain(kind: TrialKind) -> list[tuple[TaskName, str | None]]:
    """A run's tasks in the order its canvas sends them (services.worker.orchestration)."""
    out: list[tuple[TaskName, str | None]] = []
    for step in steps_for(role(kind.value, False), RunConfig()):
        name = TaskName(task_name(step))
        out += [(name, c) for c in CAMERAS] if step.per_camera else [(name, None)]
    return out


def _check_done(url: str, run_ids: list[int]) -> None:
    """Say so when a run stopped short (a task skipped its step): the rest went unrehearsed."""
    with session_scope(url) as db:
        short = [r for r in run_ids if db.get_one(Run, r).status != RunStatus.DONE]
    if short:
        log.warning("warm-up: the rehearsal's run(s) %s did not get done", short)


def rehearse() -> float:
    """Run the rehearsal; its seconds. A failure is logged, never raised: the worker starts
    anyway, and its first task pays what the rehearsal would have."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="markerflow-rehearsal-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'rehearsal.db'}"
        store = LocalArtifactStore(Path(tmp) / "artifacts")
        task: Any = _Task()
        try:
            seeded = _seed(url, store)
            for run_id, kind in seeded:
                for name, camera in _chain(kind):
                    where = (url, store)
                    tasks.run_step(task, run_id, name, camera, where=where, compute=_touch_outputs)
                tasks.finalize_run(task, run_id, where=(url, store))
            _check_done(url, [run_id for run_id, _ in seeded])
        except REHEARSAL_ERRORS as exc:
            log.warning("warm-up: the rehearsal of a task's bookkeeping failed: %r", exc)
        finally:
            dispose_engines(url)
    return time.perf_counter() - start
