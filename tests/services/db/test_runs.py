from __future__ import annotations

import pytest
from sqlalchemy.orm import Session

from services.db.capture import create_session, create_trial
from services.db.enums import RunStatus, StepName, StepStatus, TrialKind
from services.db.errors import FieldValidationError, IllegalTransitionError, NotFoundError
from services.db.runs import (
    create_run,
    finish_run,
    get_owned_run,
    list_runs,
    set_current_run,
    settings_hash,
    start_run,
    update_step,
)
from services.db.subjects import create_subject
from services.db.tables import Run, Trial, User

SETTINGS = {"filtering": {"cutoff_hz": 6.0, "order": 4}, "sync": {"max_lag_s": 2.0}}
MODELS = {"pose": "rtmpose-m/1.0", "enhancer": "opencap-v0.3/0.3"}


@pytest.fixture
def trial(db: Session, owner: User) -> Trial:
    subject = create_subject(db, owner_id=owner.id, name="S01", height_m=1.8, mass_kg=75)
    session = create_session(db, owner_id=owner.id, subject_id=subject.id)
    return create_trial(db, session, name="walk", kind=TrialKind.DYNAMIC)


def _run(db: Session, trial: Trial, **kw) -> Run:
    return create_run(
        db, trial, pipeline_version="0.1.0", model_versions=MODELS, settings=SETTINGS, **kw
    )


def test_settings_hash_is_canonical() -> None:
    reordered = {"sync": {"max_lag_s": 2.0}, "filtering": {"order": 4, "cutoff_hz": 6.0}}
    assert settings_hash(SETTINGS) == settings_hash(reordered)
    assert settings_hash(SETTINGS) != settings_hash({**SETTINGS, "sync": {"max_lag_s": 3.0}})
    with pytest.raises(FieldValidationError) as caught:
        settings_hash({"cutoff_hz": float("nan")})
    assert caught.value.field == "settings"


def test_run_is_created_with_its_steps_and_made_current(db: Session, trial: Trial) -> None:
    run = _run(db, trial)
    db.expire_all()

    assert run.status is RunStatus.QUEUED
    assert run.settings == SETTINGS
    assert run.model_versions == MODELS
    assert run.settings_hash == settings_hash(SETTINGS)
    assert [s.name for s in run.steps] == list(StepName)
    assert {s.status for s in run.steps} == {StepStatus.PENDING}
    assert trial.current_run_id == run.id
    assert trial.current_run is run

    second = _run(db, trial, steps=[StepName.SCALING, StepName.IK], make_current=False)
    assert [s.name for s in second.steps] == [StepName.SCALING, StepName.IK]
    assert trial.current_run_id == run.id
    set_current_run(db, trial, second)
    assert trial.current_run_id == second.id


def test_run_of_another_trial_cannot_be_current(db: Session, trial: Trial) -> None:
    other = create_trial(db, trial.session, name="static", kind=TrialKind.STATIC)
    run = _run(db, other)
    with pytest.raises(FieldValidationError):
        set_current_run(db, trial, run)


def test_run_life_cycle(db: Session, trial: Trial) -> None:
    run = _run(db, trial)
    start_run(db, run, worker="gpu-1/4242")
    started = run.started_at
    assert (run.status, run.worker) == (RunStatus.RUNNING, "gpu-1/4242")
    start_run(db, run, worker="gpu-2/17")  # a redelivered task takes it over
    assert run.started_at == started
    finish_run(db, run)
    assert run.status is RunStatus.DONE
    assert run.finished_at is not None and run.finished_at >= started
    with pytest.raises(IllegalTransitionError):
        start_run(db, run, worker="gpu-1/1")

    failed = _run(db, trial)
    start_run(db, failed, worker="w")
    finish_run(db, failed, error_type="SyncError", error_message="cam1: no overlap")
    assert (failed.status, failed.error_type) == (RunStatus.FAILED, "SyncError")


def test_step_updates(db: Session, trial: Trial) -> None:
    run = _run(db, trial)
    pose = update_step(db, run_id=run.id, name=StepName.POSE, status=StepStatus.RUNNING)
    assert (pose.attempts, pose.progress_pct) == (1, 0.0)
    update_step(db, run_id=run.id, name=StepName.POSE, status=StepStatus.RUNNING, progress_pct=40.0)
    assert (pose.attempts, pose.progress_pct) == (1, 40.0)
    update_step(
        db,
        run_id=run.id,
        name=StepName.POSE,
        status=StepStatus.FAILED,
        error_type="PoseError",
        error_message="cam0: no person",
        seconds=3.5,
    )
    assert (pose.status, pose.error_type, pose.seconds) == (StepStatus.FAILED, "PoseError", 3.5)

    update_step(db, run_id=run.id, name=StepName.POSE, status=StepStatus.RUNNING)
    assert (pose.attempts, pose.error_type, pose.error_message) == (2, None, None)
    update_step(db, run_id=run.id, name=StepName.POSE, status=StepStatus.DONE, seconds=8.0)
    assert (pose.status, pose.progress_pct, pose.seconds) == (StepStatus.DONE, 100.0, 8.0)

    with pytest.raises(FieldValidationError) as caught:
        update_step(
            db, run_id=run.id, name=StepName.SYNC, status=StepStatus.RUNNING, progress_pct=101
        )
    assert caught.value.field == "progress_pct"
    partial = _run(db, trial, steps=[StepName.IK])
    with pytest.raises(NotFoundError):
        update_step(db, run_id=partial.id, name=StepName.POSE, status=StepStatus.RUNNING)


def test_owned_run_and_list(db: Session, owner: User, stranger: User, trial: Trial) -> None:
    runs = [_run(db, trial) for _ in range(3)]
    start_run(db, runs[0], worker="w")

    assert get_owned_run(db, owner_id=owner.id, run_id=runs[0].id) is runs[0]
    assert get_owned_run(db, owner_id=stranger.id, run_id=runs[0].id) is None
    assert list_runs(db, owner_id=stranger.id).count == 0
    assert list_runs(db, owner_id=owner.id, trial_id=trial.id).count == 3
    running = list_runs(db, owner_id=owner.id, status=RunStatus.RUNNING)
    assert [r.id for r in running.data] == [runs[0].id]
