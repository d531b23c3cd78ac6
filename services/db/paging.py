"""`{data, count}` pages and the date-range filter the list endpoints share."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, Generic, TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.orm import InstrumentedAttribute, Session

from services.db.errors import FieldValidationError

T = TypeVar("T")

MAX_LIMIT = 500


@dataclass(frozen=True)
class Page(Generic[T]):
    """One page of rows and the total count matching the filters (ignoring offset/limit)."""

    data: list[T]
    count: int


def paginate(db: Session, stmt: Select[tuple[T]], *, offset: int, limit: int) -> Page[T]:
    """Run `stmt` (already filtered and ordered) for one page, plus a count of all matches."""
    if offset < 0:
        raise FieldValidationError("offset", f"must be >= 0, got {offset}")
    if not 1 <= limit <= MAX_LIMIT:
        raise FieldValidationError("limit", f"must be between 1 and {MAX_LIMIT}, got {limit}")
    # The count rides along with the page as a window function: one query, not two.
    rows = db.execute(stmt.add_columns(func.count().over()).offset(offset).limit(limit)).all()
    if rows:
        return Page(data=[row[0] for row in rows], count=rows[0][1])
    if offset == 0:
        return Page(data=[], count=0)
    # Past the last page: no row to carry the count.
    count_stmt = select(func.count()).select_from(stmt.order_by(None).subquery())
    return Page(data=[], count=db.scalar(count_stmt) or 0)


def created_between(
    stmt: Select[Any],
    column: InstrumentedAttribute[datetime],
    *,
    created_after: datetime | None,
    created_before: datetime | None,
) -> Select[Any]:
    """Filter to `created_after <= column < created_before`; either bound may be None. A range
    that ends before it starts matches nothing (an empty page, as the spec allows it)."""
    for field, value in (("created_after", created_after), ("created_before", created_before)):
        if value is not None and value.utcoffset() is None:
            raise FieldValidationError(field, "must be timezone-aware, e.g. 2024-05-01T00:00Z")
    if created_after is not None:
        stmt = stmt.where(column >= created_after)
    if created_before is not None:
        stmt = stmt.where(column < created_before)
    return stmt
