from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from services.db.capture import (
    add_upload,
    create_session,
    create_trial,
    get_owned_session,
    get_owned_trial,
    list_sessions,
    list_trials,
    list_uploads,
    set_calibration,
    set_trial_status,
)
from services.db.enums import TrialKind, TrialStatus, UploadKind
from services.db.errors import FieldValidationError, IllegalTransitionError, NotFoundError
from services.db.subjects import create_subject
from services.db.tables import CaptureSession, Subject, Trial, Upload, User

SHA = "ab" * 32


@pytest.fixture
def capture(db: Session, owner: User) -> CaptureSession:
    subject = create_subject(db, owner_id=owner.id, name="S01", height_m=1.8, mass_kg=75)
    return create_session(db, owner_id=owner.id, subject_id=subject.id)


def _upload(db: Session, trial: Trial, camera: str = "cam0", key: str = "k/0.mp4", **kw):
    fields = {
        "kind": UploadKind.VIDEO,
        "filename": "IMG_0001.MOV",
        "storage_key": key,
        "size_bytes": 1234,
        "sha256": SHA,
        "fps": 59.94,
        "frame_count": 600,
        "width": 1920,
        "height": 1080,
    } | kw
    return add_upload(db, trial, camera=camera, **fields)


def test_session_needs_an_owned_subject(db: Session, owner: User, stranger: User) -> None:
    theirs = create_subject(db, owner_id=stranger.id, name="X", height_m=1.6, mass_kg=60)
    with pytest.raises(NotFoundError):
        create_session(db, owner_id=owner.id, subject_id=theirs.id)


def test_owned_gets_hide_other_users_objects(
    db: Session, owner: User, stranger: User, capture: CaptureSession
) -> None:
    trial = create_trial(db, capture, name="walk", kind=TrialKind.DYNAMIC)

    assert get_owned_session(db, owner_id=owner.id, session_id=capture.id) is capture
    assert get_owned_trial(db, owner_id=owner.id, trial_id=trial.id) is trial
    assert get_owned_session(db, owner_id=stranger.id, session_id=capture.id) is None
    assert get_owned_trial(db, owner_id=stranger.id, trial_id=trial.id) is None
    assert get_owned_trial(db, owner_id=owner.id, trial_id=trial.id + 10_000) is None


def test_calibration_round_trips_as_json(db: Session, capture: CaptureSession) -> None:
    calibration = {
        "cameras": [
            {
                "name": "cam0",
                "K": [[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]],
                "dist": [0.1, -0.05],
            }
        ]
    }
    set_calibration(db, capture, calibration)
    db.flush()
    db.expire(capture)
    assert capture.calibration == calibration


def test_trial_follows_its_life_cycle(db: Session, capture: CaptureSession) -> None:
    trial = create_trial(db, capture, name="static", kind=TrialKind.STATIC)
    assert trial.status is TrialStatus.CREATED
    for status in (
        "uploaded",
        "queued",
        "processing",
        "failed",
        "queued",
        "processing",
        "done",
        "queued",
    ):
        set_trial_status(db, trial, TrialStatus(status))
        assert trial.status == status
    set_trial_status(db, trial, TrialStatus.QUEUED)  # repeating a status is a no-op


@pytest.mark.parametrize(
    ("path", "illegal"),
    [
        ([], TrialStatus.DONE),
        ([], TrialStatus.PROCESSING),
        ([TrialStatus.UPLOADED], TrialStatus.CREATED),
        (
            [TrialStatus.UPLOADED, TrialStatus.QUEUED, TrialStatus.PROCESSING, TrialStatus.DONE],
            TrialStatus.PROCESSING,
        ),
    ],
)
def test_illegal_transitions_raise_and_leave_status(
    db: Session, capture: CaptureSession, path: list[TrialStatus], illegal: TrialStatus
) -> None:
    trial = create_trial(db, capture, name="t", kind=TrialKind.DYNAMIC)
    for status in path:
        set_trial_status(db, trial, status)
    before = trial.status
    with pytest.raises(IllegalTransitionError) as caught:
        set_trial_status(db, trial, illegal)
    assert (caught.value.current, caught.value.target) == (before.value, illegal.value)
    assert trial.status is before


def test_upload_per_camera_replaces_and_reports_old_key(
    db: Session, capture: CaptureSession
) -> None:
    trial = create_trial(db, capture, name="walk", kind=TrialKind.DYNAMIC)
    first, replaced = _upload(db, trial, "cam0", key="a.mp4")
    assert replaced is None
    _upload(db, trial, "cam1", key="b.mp4")
    again, replaced = _upload(db, trial, "cam0", key="c.mp4", size_bytes=5 * 1024**3)

    assert again.id == first.id
    assert replaced == "a.mp4"
    assert [(u.camera, u.storage_key) for u in list_uploads(db, trial_id=trial.id)] == [
        ("cam0", "c.mp4"),
        ("cam1", "b.mp4"),
    ]
    db.expire(again)
    assert again.size_bytes == 5 * 1024**3  # BIGINT: videos pass 2 GiB


def test_database_enforces_one_upload_per_camera(db: Session, capture: CaptureSession) -> None:
    trial = create_trial(db, capture, name="walk", kind=TrialKind.DYNAMIC)
    _upload(db, trial, "cam0")
    db.add(
        Upload(
            trial_id=trial.id,
            camera="cam0",
            kind=UploadKind.VIDEO,
            filename="x",
            storage_key="x",
            size_bytes=1,
            sha256=SHA,
        )
    )
    with pytest.raises(IntegrityError):
        db.flush()


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("camera", ""),
        ("filename", "x" * 256),
        ("sha256", "nothex"),
        ("size_bytes", -1),
        ("fps", 0.0),
        ("width", 0),
    ],
)
def test_upload_validation_names_the_field(
    db: Session, capture: CaptureSession, field: str, value: object
) -> None:
    trial = create_trial(db, capture, name="walk", kind=TrialKind.DYNAMIC)
    kwargs = {"camera": value} if field == "camera" else {field: value}
    camera = kwargs.pop("camera", "cam0")
    with pytest.raises(FieldValidationError) as caught:
        _upload(db, trial, camera, **kwargs)
    assert caught.value.field == field


def test_trial_list_pages_and_filters(
    db: Session, owner: User, stranger: User, capture: CaptureSession
) -> None:
    trials = [create_trial(db, capture, name=f"t{i}", kind=TrialKind.DYNAMIC) for i in range(5)]
    base = datetime(2024, 5, 1, tzinfo=UTC)
    for i, trial in enumerate(trials):
        trial.created_at = base + timedelta(days=i)
    for trial in trials[:2]:
        set_trial_status(db, trial, TrialStatus.UPLOADED)
    other = create_subject(db, owner_id=stranger.id, name="X", height_m=1.6, mass_kg=60)
    theirs = create_session(db, owner_id=stranger.id, subject_id=other.id)
    create_trial(db, theirs, name="theirs", kind=TrialKind.DYNAMIC)
    db.flush()

    page = list_trials(db, owner_id=owner.id, limit=2)
    assert page.count == 5
    assert [t.name for t in page.data] == ["t4", "t3"]  # newest first
    page = list_trials(db, owner_id=owner.id, offset=4, limit=2)
    assert [t.name for t in page.data] == ["t0"]

    uploaded = list_trials(db, owner_id=owner.id, status=TrialStatus.UPLOADED)
    assert (uploaded.count, {t.name for t in uploaded.data}) == (2, {"t0", "t1"})

    window = list_trials(
        db,
        owner_id=owner.id,
        created_after=base + timedelta(days=1),
        created_before=base + timedelta(days=3),
    )
    assert [t.name for t in window.data] == ["t2", "t1"]
    # Offsets are honoured when comparing: 02:00+02:00 is midnight UTC.
    cest = datetime(2024, 5, 3, 2, 0, tzinfo=timezone(timedelta(hours=2)))
    assert list_trials(db, owner_id=owner.id, created_after=cest).count == 3


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"limit": 0}, "limit"),
        ({"limit": 10_000}, "limit"),
        ({"offset": -1}, "offset"),
        ({"created_after": datetime(2024, 1, 1)}, "created_after"),
    ],
)
def test_bad_list_arguments_name_the_field(
    db: Session, owner: User, kwargs: dict, field: str
) -> None:
    with pytest.raises(FieldValidationError) as caught:
        list_trials(db, owner_id=owner.id, **kwargs)
    assert caught.value.field == field


def test_a_reversed_date_range_is_an_empty_page(db: Session, owner: User) -> None:
    """What the spec allows (issue 27): `created_after` later than `created_before` matches
    nothing, and says so with an empty page rather than a 422."""
    page = list_trials(
        db,
        owner_id=owner.id,
        created_after=datetime(2024, 2, 1, tzinfo=UTC),
        created_before=datetime(2024, 1, 1, tzinfo=UTC),
    )
    assert page.data == [] and page.count == 0


def test_sessions_list_filters_by_subject(db: Session, owner: User) -> None:
    a = create_subject(db, owner_id=owner.id, name="A", height_m=1.7, mass_kg=70)
    b = create_subject(db, owner_id=owner.id, name="B", height_m=1.7, mass_kg=70)
    create_session(db, owner_id=owner.id, subject_id=a.id)
    create_session(db, owner_id=owner.id, subject_id=b.id)
    create_session(db, owner_id=owner.id, subject_id=b.id)
    assert list_sessions(db, owner_id=owner.id).count == 3
    assert list_sessions(db, owner_id=owner.id, subject_id=b.id).count == 2


def test_subject_with_sessions_cannot_be_deleted(db: Session, capture: CaptureSession) -> None:
    # Also proves SQLite runs with PRAGMA foreign_keys=ON.
    db.delete(db.get(Subject, capture.subject_id))
    with pytest.raises(IntegrityError):
        db.flush()


def test_deleting_a_session_deletes_its_trials(db: Session, capture: CaptureSession) -> None:
    trial = create_trial(db, capture, name="walk", kind=TrialKind.DYNAMIC)
    _upload(db, trial)
    trial_id = trial.id
    db.delete(capture)
    db.flush()
    db.expunge_all()
    assert db.get(Trial, trial_id) is None
    assert db.scalars(select(Upload).where(Upload.trial_id == trial_id)).all() == []
