from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.db.artifacts import list_artifacts, upsert_artifact
from services.db.capture import create_session, create_trial
from services.db.enums import ArtifactKind, StepName, TrialKind
from services.db.runs import create_run
from services.db.subjects import create_subject
from services.db.tables import Artifact, User


def _run_id(db: Session, owner: User) -> int:
    subject = create_subject(db, owner_id=owner.id, name="S01", height_m=1.8, mass_kg=75)
    session = create_session(db, owner_id=owner.id, subject_id=subject.id)
    trial = create_trial(db, session, name="walk", kind=TrialKind.DYNAMIC)
    run = create_run(db, trial, pipeline_version="0.1.0", model_versions={}, settings={})
    return run.id


def test_upsert_twice_keeps_one_row_with_the_latest_values(db: Session, owner: User) -> None:
    run_id = _run_id(db, owner)
    key = f"sessions/1/trials/1/runs/{run_id}/kinematics_mot.mot"
    first = upsert_artifact(
        db,
        run_id=run_id,
        step=StepName.IK,
        kind=ArtifactKind.KINEMATICS_MOT,
        storage_key=key,
        size_bytes=100,
        sha256="a" * 64,
    )
    second = upsert_artifact(
        db,
        run_id=run_id,
        step=StepName.IK,
        kind=ArtifactKind.KINEMATICS_MOT,
        storage_key=key,
        size_bytes=250,
        sha256="b" * 64,
    )

    assert second.id == first.id
    assert second is first  # the session's copy is refreshed, not left stale
    assert (first.size_bytes, first.sha256) == (250, "b" * 64)
    count = db.scalar(select(func.count()).select_from(Artifact).where(Artifact.run_id == run_id))
    assert count == 1


def test_same_kind_at_other_keys_are_separate(db: Session, owner: User) -> None:
    run_id = _run_id(db, owner)
    for cam in range(3):
        for _ in range(2):
            upsert_artifact(
                db,
                run_id=run_id,
                step=StepName.POSE,
                kind=ArtifactKind.KEYPOINTS_2D,
                storage_key=f"runs/{run_id}/cam{cam}/keypoints_2d.npz",
                size_bytes=10,
                sha256="c" * 64,
            )
    upsert_artifact(
        db,
        run_id=run_id,
        step=StepName.SCALING,
        kind=ArtifactKind.SCALED_OSIM,
        storage_key=f"runs/{run_id}/scaled_osim.osim",
        size_bytes=10,
        sha256="d" * 64,
    )
    kinds = [a.kind for a in list_artifacts(db, run_id=run_id)]
    assert sorted(kinds) == sorted([ArtifactKind.KEYPOINTS_2D] * 3 + [ArtifactKind.SCALED_OSIM])
