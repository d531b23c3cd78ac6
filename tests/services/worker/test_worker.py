"""A real worker on the embedded stack (SQLite database, SQLite broker, SQLite results)."""

from __future__ import annotations

import json

import pytest
from sqlalchemy import select, update

from pipeline.config import RunConfig
from pipeline.enhancement.choice import default_enhancer
from pipeline.io.mot import read_mot
from pipeline.metrics import kinematic_error
from pipeline.report import read_report
from pipeline.run.steps import configured_steps
from services.db import runs
from services.db.engine import session_scope
from services.db.enums import (
    ArtifactKind,
    RunStatus,
    StepName,
    StepStatus,
    TrialKind,
    TrialStatus,
)
from services.db.tables import Artifact, Run, RunStep, Trial, Upload
from tests.services.worker import scene
from tests.services.worker.conftest import Stack, artifact_rows, wait_for, wait_runs

pytestmark = [
    pytest.mark.slow,
    # kombu's SQLAlchemy transport models use a loader SQLAlchemy 2.1 deprecates.
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]

STATIC_KINDS = {
    ArtifactKind.KEYPOINTS_2D,
    ArtifactKind.KEYPOINTS_TRC,
    ArtifactKind.VIEWS_2D,
    ArtifactKind.MARKERS_TRC,
    ArtifactKind.MARKERS_C3D,
    ArtifactKind.SCALED_OSIM,
    ArtifactKind.REPORT_JSON,
}
DYNAMIC_KINDS = (STATIC_KINDS - {ArtifactKind.SCALED_OSIM}) | {
    ArtifactKind.KINEMATICS_MOT,
    ArtifactKind.IK_ERRORS,
    ArtifactKind.BODY_TRANSFORMS,
    ArtifactKind.UNCERTAINTY_JSON,
}
# Joint angles from IK on enhanced markers of projected, re-triangulated keypoints vs the truth.
MEAN_ROTATION_TOL_DEG = 5.0
MAX_ROTATION_TOL_DEG = 10.0


def _steps(url: str, run_id: int) -> dict[StepName, RunStep]:
    with session_scope(url) as db:
        return {s.name: s for s in db.scalars(select(RunStep).where(RunStep.run_id == run_id))}


def _run(url: str, run_id: int) -> Run:
    with session_scope(url) as db:
        return db.get_one(Run, run_id)


def _trial(url: str, trial_id: int) -> Trial:
    with session_scope(url) as db:
        return db.get_one(Trial, trial_id)


def _check_artifacts(stack: Stack, run_id: int, kinds: set[ArtifactKind]) -> None:
    rows = artifact_rows(stack.url, run_id)
    keys = [r[2] for r in rows]
    assert len(keys) == len(set(keys)), "an artifact is registered twice"
    assert {ArtifactKind(r[1]) for r in rows} == kinds
    assert sum(r[1] == ArtifactKind.KEYPOINTS_2D for r in rows) == 2  # one per camera
    for _, _, key, size, sha in rows:
        path = stack.store.path_for(key)
        assert path.stat().st_size == size and scene.sha256(path) == sha


def _mot(stack: Stack, run_id: int):
    with session_scope(stack.url) as db:
        key = db.scalar(
            select(Artifact.storage_key).where(
                Artifact.run_id == run_id, Artifact.kind == ArtifactKind.KINEMATICS_MOT
            )
        )
    return read_mot(stack.store.path_for(key))


@pytest.fixture(scope="module")
def processed(sqlite_stack: Stack) -> scene.SessionIds:
    """A session's static and dynamic trials, queued together as one session canvas."""
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "jump": (TrialKind.DYNAMIC, "drop_jump", None),
        },
    )
    run_ids = [t.run_id for t in ids.trials.values()]
    task_ids = sqlite_stack.dispatcher.enqueue_runs(run_ids)
    assert set(task_ids) == set(run_ids)
    wait_runs(sqlite_stack, run_ids)
    return ids


def test_session_canvas_runs_every_step(sqlite_stack: Stack, processed: scene.SessionIds) -> None:
    for name, kinds in (("static", STATIC_KINDS), ("jump", DYNAMIC_KINDS)):
        ids = processed.trials[name]
        run = _run(sqlite_stack.url, ids.run_id)
        assert run.status == RunStatus.DONE, (run.error_type, run.error_message)
        assert run.worker and "pid" in run.worker
        assert run.started_at is not None and run.finished_at is not None
        assert _trial(sqlite_stack.url, ids.trial_id).status == TrialStatus.DONE
        steps = _steps(sqlite_stack.url, ids.run_id)
        # Every step of its config (dynamics is off in the scene's settings: no such step).
        configured = configured_steps(RunConfig.from_dict(scene.SETTINGS))
        assert set(steps) == {StepName(n) for n in configured} and StepName.DYNAMICS not in steps
        for step in steps.values():
            assert step.status == StepStatus.DONE and step.progress_pct == 100.0
            assert step.attempts <= 1 and step.seconds is not None
        _check_artifacts(sqlite_stack, ids.run_id, kinds)

    jump = processed.trials["jump"].run_id
    truth = scene.trial("drop_jump").coordinates
    err = kinematic_error(truth, _mot(sqlite_stack, jump))
    assert err.rot_mean_deg < MEAN_ROTATION_TOL_DEG, err.summary()
    assert err.rot_max_deg < MAX_ROTATION_TOL_DEG, err.summary()

    report_key = next(r[2] for r in artifact_rows(sqlite_stack.url, jump) if "report" in r[1])
    report = json.loads(sqlite_stack.store.path_for(report_key).read_text())
    assert report["status"] == "done" and report["trial"] == "jump"
    assert read_report(report).service.run_id == jump  # the one schema
    assert list(report["steps"]["pose"]) == ["cam0", "cam1"]
    assert {"pose:cam0", "pose:cam1", "triangulation", "enhancement", "ik"} <= set(
        report["seconds"]
    )
    # enhancer.model 'auto' was resolved from the stub's BODY_25 keypoints, and recorded
    ran = {
        "name": default_enhancer("body-25"),
        "version": report["steps"]["enhancement"]["version"],
    }
    assert report["steps"]["enhancement"]["layout"] == "body-25"
    assert _run(sqlite_stack.url, jump).model_versions["enhancer"] == ran
    assert report["versions"]["models"]["enhancer"] == ran


def test_retry_resumes_at_the_failed_step_and_duplicates_nothing(
    sqlite_stack: Stack, processed: scene.SessionIds
) -> None:
    run_id = processed.trials["jump"].run_id
    trial_id = processed.trials["jump"].trial_id
    before = artifact_rows(sqlite_stack.url, run_id)
    # As if the run had failed at enhancement: the API's retry then requeues it.
    with session_scope(sqlite_stack.url) as db:
        db.execute(update(Run).where(Run.id == run_id).values(status=RunStatus.FAILED))
        db.execute(
            update(RunStep)
            .where(RunStep.run_id == run_id, RunStep.name == StepName.ENHANCEMENT)
            .values(status=StepStatus.FAILED)
        )
        db.execute(
            update(RunStep)
            .where(RunStep.run_id == run_id, RunStep.name == StepName.IK)
            .values(status=StepStatus.PENDING)
        )
        db.expire_all()
        runs.requeue_run(db, db.get_one(Run, run_id))
        db.execute(update(Trial).where(Trial.id == trial_id).values(status=TrialStatus.QUEUED))
    sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_runs(sqlite_stack, [run_id])

    assert _run(sqlite_stack.url, run_id).status == RunStatus.DONE
    steps = _steps(sqlite_stack.url, run_id)
    assert steps[StepName.POSE].attempts == 1  # skipped: done, artifacts exist
    assert steps[StepName.TRIANGULATION].attempts == 1
    assert steps[StepName.ENHANCEMENT].attempts == 2
    assert steps[StepName.IK].attempts == 2
    after = artifact_rows(sqlite_stack.url, run_id)
    assert [r[:3] for r in after] == [r[:3] for r in before]  # same rows, none added
    assert {r[2]: r[4] for r in after if r[1] == "markers_trc"} == {
        r[2]: r[4] for r in before if r[1] == "markers_trc"
    }

    # Sending the whole (now done) run's canvas again changes nothing.
    sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_for(
        lambda: (
            sqlite_stack.worker.log_path.read_text().count(
                f"'run_id': {run_id}, 'task': 'markerflow.finalize', 'skipped'"
            )
            >= 1
        ),
        30,
        "the resent finalize to be skipped",
        sqlite_stack.worker,
    )
    assert artifact_rows(sqlite_stack.url, run_id) == after
    assert _steps(sqlite_stack.url, run_id)[StepName.IK].attempts == 2


def test_ik_without_a_processed_static_trial_fails_clearly(sqlite_stack: Stack) -> None:
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "jump": (TrialKind.DYNAMIC, "drop_jump", None),
        },
        queue=("jump",),
    )
    run_id = ids.trials["jump"].run_id
    sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_runs(sqlite_stack, [run_id])

    run = _run(sqlite_stack.url, run_id)
    assert run.status == RunStatus.FAILED
    assert run.error_type == "PipelineError"
    assert "process the static trial first" in run.error_message
    assert _trial(sqlite_stack.url, ids.trials["jump"].trial_id).status == TrialStatus.FAILED
    steps = _steps(sqlite_stack.url, run_id)
    ik = steps[StepName.IK]
    assert ik.status == StepStatus.FAILED and ik.error_message == run.error_message
    assert ik.attempts == 0  # it failed before starting, and was not retried
    for name in (StepName.POSE, StepName.TRIANGULATION, StepName.ENHANCEMENT):
        assert steps[name].status == StepStatus.DONE
    kinds = {r[1] for r in artifact_rows(sqlite_stack.url, run_id)}
    earlier = {"keypoints_2d", "keypoints_trc", "views_2d", "markers_trc", "markers_c3d"}
    assert kinds == earlier  # earlier steps' artifacts are kept


def test_a_worker_killed_mid_step_is_redelivered(sqlite_stack: Stack) -> None:
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "long": (TrialKind.DYNAMIC, "sit_to_stand", 10.0),
        },
    )
    run_id = ids.trials["long"].run_id
    sqlite_stack.dispatcher.enqueue_runs([t.run_id for t in ids.trials.values()])

    def ik_running() -> bool:
        return _steps(sqlite_stack.url, run_id)[StepName.IK].status == StepStatus.RUNNING

    wait_for(ik_running, 60, "the long trial's IK to start", sqlite_stack.worker)
    sqlite_stack.worker.kill()
    assert _run(sqlite_stack.url, run_id).status == RunStatus.RUNNING
    assert ik_running()

    sqlite_stack.restart_worker()
    wait_runs(sqlite_stack, [run_id], timeout_s=60)
    run = _run(sqlite_stack.url, run_id)
    assert run.status == RunStatus.DONE, (run.error_type, run.error_message)
    steps = _steps(sqlite_stack.url, run_id)
    assert steps[StepName.IK].attempts == 2
    assert all(s.status == StepStatus.DONE for s in steps.values())
    _check_artifacts(sqlite_stack, run_id, DYNAMIC_KINDS)
    truth = scene.trial("sit_to_stand", 10.0)
    assert _mot(sqlite_stack, run_id).values.shape[0] == truth.coordinates.values.shape[0]


def test_a_failed_static_trial_fails_the_session_canvas_dependents(sqlite_stack: Stack) -> None:
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "jump": (TrialKind.DYNAMIC, "drop_jump", None),
        },
    )
    with session_scope(sqlite_stack.url) as db:
        key = db.scalar(
            select(Upload.storage_key).where(
                Upload.trial_id == ids.trials["static"].trial_id, Upload.camera == "cam1"
            )
        )
    sqlite_stack.store.path_for(key).write_bytes(b"not an npz")  # a corrupt upload
    run_ids = [t.run_id for t in ids.trials.values()]
    sqlite_stack.dispatcher.enqueue_runs(run_ids)
    wait_runs(sqlite_stack, run_ids)

    static = _run(sqlite_stack.url, ids.trials["static"].run_id)
    assert static.status == RunStatus.FAILED and static.error_type == "KeypointFileError"
    pose = _steps(sqlite_stack.url, static.id)[StepName.POSE]
    assert pose.status == StepStatus.FAILED and "cannot read" in pose.error_message
    assert pose.attempts == 1  # a PipelineError is not retried
    jump = _run(sqlite_stack.url, ids.trials["jump"].run_id)
    assert jump.status == RunStatus.FAILED and jump.error_type == "StaticTrialFailed"
    assert "process the static trial first" in jump.error_message
    assert _trial(sqlite_stack.url, ids.trials["jump"].trial_id).status == TrialStatus.FAILED
