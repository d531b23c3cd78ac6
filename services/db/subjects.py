"""Subjects: the people captured, with the anthropometrics scaling needs."""

from __future__ import annotations

import math

from sqlalchemy import select
from sqlalchemy.orm import Session

from pipeline.subject_limits import HEIGHT_RANGE_M, MASS_RANGE_KG
from services.db.enums import Sex
from services.db.errors import FieldValidationError
from services.db.paging import Page, paginate
from services.db.tables import Subject


def _check_range(field: str, value: float, bounds: tuple[float, float], unit: str) -> float:
    low, high = bounds
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise FieldValidationError(field, f"must be a number of {unit}, got {value!r}")
    if not low <= value <= high:
        raise FieldValidationError(field, f"must be between {low} and {high} {unit}, got {value}")
    return float(value)


def _check_name(name: str) -> str:
    name = name.strip()
    if not name or len(name) > 200:
        raise FieldValidationError("name", "must be 1-200 characters")
    return name


def create_subject(
    db: Session,
    *,
    owner_id: int,
    name: str,
    height_m: float | None,
    mass_kg: float,
    sex: Sex | None = None,
    notes: str = "",
) -> Subject:
    """``height_m`` None: the pipeline estimates it from each run's keypoints."""
    subject = Subject(
        owner_id=owner_id,
        name=_check_name(name),
        height_m=None
        if height_m is None
        else _check_range("height_m", height_m, HEIGHT_RANGE_M, "m"),
        mass_kg=_check_range("mass_kg", mass_kg, MASS_RANGE_KG, "kg"),
        sex=sex,
        notes=notes,
    )
    db.add(subject)
    db.flush()
    return subject


def update_subject(
    db: Session,
    subject: Subject,
    *,
    name: str | None = None,
    height_m: float | None = None,
    mass_kg: float | None = None,
    sex: Sex | None = None,
    notes: str | None = None,
) -> Subject:
    """Change the fields given (None leaves a field as it is)."""
    if name is not None:
        subject.name = _check_name(name)
    if height_m is not None:
        subject.height_m = _check_range("height_m", height_m, HEIGHT_RANGE_M, "m")
    if mass_kg is not None:
        subject.mass_kg = _check_range("mass_kg", mass_kg, MASS_RANGE_KG, "kg")
    if sex is not None:
        subject.sex = sex
    if notes is not None:
        subject.notes = notes
    db.flush()
    return subject


def get_owned_subject(db: Session, *, owner_id: int, subject_id: int) -> Subject | None:
    """The subject, or None if it does not exist or belongs to someone else (answer 404)."""
    subject = db.get(Subject, subject_id)
    if subject is None or subject.owner_id != owner_id:
        return None
    return subject


def list_subjects(
    db: Session, *, owner_id: int, offset: int = 0, limit: int = 100
) -> Page[Subject]:
    stmt = (
        select(Subject)
        .where(Subject.owner_id == owner_id)
        .order_by(Subject.created_at.desc(), Subject.id.desc())
    )
    return paginate(db, stmt, offset=offset, limit=limit)
