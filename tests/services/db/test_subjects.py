from __future__ import annotations

import math

import pytest
from sqlalchemy.orm import Session

from services.db.enums import Sex
from services.db.errors import FieldValidationError
from services.db.subjects import create_subject, get_owned_subject, list_subjects, update_subject
from services.db.tables import User


def _subject(db: Session, owner: User, **overrides):
    fields = {"name": "S01", "height_m": 1.75, "mass_kg": 70.0} | overrides
    return create_subject(db, owner_id=owner.id, **fields)


def test_create_and_get_owned(db: Session, owner: User, stranger: User) -> None:
    subject = _subject(db, owner, sex=Sex.FEMALE, notes="left-handed")

    assert get_owned_subject(db, owner_id=owner.id, subject_id=subject.id) is subject
    assert get_owned_subject(db, owner_id=stranger.id, subject_id=subject.id) is None
    assert get_owned_subject(db, owner_id=owner.id, subject_id=subject.id + 10_000) is None
    assert subject.sex is Sex.FEMALE


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("height_m", 0.49),
        ("height_m", 2.51),
        ("height_m", math.nan),
        ("height_m", 175),
        ("mass_kg", 9.9),
        ("mass_kg", 300.1),
        ("mass_kg", math.inf),
        ("name", "   "),
    ],
)
def test_out_of_range_values_name_the_field(
    db: Session, owner: User, field: str, value: object
) -> None:
    with pytest.raises(FieldValidationError) as caught:
        _subject(db, owner, **{field: value})
    assert caught.value.field == field
    assert field in str(caught.value)


@pytest.mark.parametrize(
    ("field", "value"), [("height_m", 0.5), ("height_m", 2.5), ("mass_kg", 10), ("mass_kg", 300)]
)
def test_range_bounds_are_inclusive(db: Session, owner: User, field: str, value: float) -> None:
    assert getattr(_subject(db, owner, **{field: value}), field) == value


def test_update_validates_too(db: Session, owner: User) -> None:
    subject = _subject(db, owner)
    update_subject(db, subject, mass_kg=82.5, notes="after season")
    assert (subject.mass_kg, subject.notes, subject.height_m) == (82.5, "after season", 1.75)
    with pytest.raises(FieldValidationError) as caught:
        update_subject(db, subject, height_m=3.0)
    assert caught.value.field == "height_m"
    assert subject.height_m == 1.75


def test_list_is_per_owner(db: Session, owner: User, stranger: User) -> None:
    for i in range(3):
        _subject(db, owner, name=f"S{i}")
    _subject(db, stranger)
    page = list_subjects(db, owner_id=owner.id, limit=2)
    assert page.count == 3
    assert len(page.data) == 2
    assert all(s.owner_id == owner.id for s in page.data)
