from __future__ import annotations

from sqlalchemy.orm import Session

from services.db.batches import batch_status_counts, create_batch, get_owned_batch, list_batches
from services.db.capture import create_session, create_trial
from services.db.enums import RunStatus, TrialKind
from services.db.runs import create_run, finish_run, start_run
from services.db.subjects import create_subject
from services.db.tables import User


def test_counts_by_status_come_from_the_runs(db: Session, owner: User, stranger: User) -> None:
    subject = create_subject(db, owner_id=owner.id, name="S01", height_m=1.8, mass_kg=75)
    session = create_session(db, owner_id=owner.id, subject_id=subject.id)
    batch = create_batch(
        db,
        owner_id=owner.id,
        filter={"kind": "dynamic"},
        settings={"filtering": {"cutoff_hz": 8.0}},
    )
    other = create_batch(db, owner_id=owner.id, filter={}, settings={})
    runs = []
    for i in range(5):
        trial = create_trial(db, session, name=f"t{i}", kind=TrialKind.DYNAMIC)
        runs.append(
            create_run(
                db,
                trial,
                pipeline_version="0.1.0",
                model_versions={},
                settings=batch.settings,
                batch_id=batch.id,
            )
        )
    create_run(
        db, trial, pipeline_version="0.1.0", model_versions={}, settings={}, batch_id=other.id
    )
    for run in runs[:3]:
        start_run(db, run, worker="w")
    finish_run(db, runs[0])
    finish_run(db, runs[1], error_type="SyncError", error_message="no overlap")

    assert batch_status_counts(db, batch_id=batch.id) == {
        RunStatus.QUEUED: 2,
        RunStatus.RUNNING: 1,
        RunStatus.DONE: 1,
        RunStatus.FAILED: 1,
    }
    assert get_owned_batch(db, owner_id=owner.id, batch_id=batch.id) is batch
    assert get_owned_batch(db, owner_id=stranger.id, batch_id=batch.id) is None
    assert list_batches(db, owner_id=owner.id).count == 2
    assert list_batches(db, owner_id=stranger.id).count == 0
