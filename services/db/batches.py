"""Batches: many runs launched with one filter and one set of settings."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.db.enums import RunStatus
from services.db.paging import Page, paginate
from services.db.tables import Batch, Run


def create_batch(
    db: Session, *, owner_id: int, filter: Mapping[str, Any], settings: Mapping[str, Any]
) -> Batch:
    batch = Batch(owner_id=owner_id, filter=dict(filter), settings=dict(settings))
    db.add(batch)
    db.flush()
    return batch


def get_owned_batch(db: Session, *, owner_id: int, batch_id: int) -> Batch | None:
    """The batch, or None if it does not exist or belongs to someone else (answer 404)."""
    batch = db.get(Batch, batch_id)
    if batch is None or batch.owner_id != owner_id:
        return None
    return batch


def list_batches(db: Session, *, owner_id: int, offset: int = 0, limit: int = 100) -> Page[Batch]:
    stmt = (
        select(Batch)
        .where(Batch.owner_id == owner_id)
        .order_by(Batch.created_at.desc(), Batch.id.desc())
    )
    return paginate(db, stmt, offset=offset, limit=limit)


def batch_status_counts(db: Session, *, batch_id: int) -> dict[RunStatus, int]:
    """{status: number of the batch's runs in it}, with every status present (0 if none)."""
    stmt = select(Run.status, func.count()).where(Run.batch_id == batch_id).group_by(Run.status)
    counts = dict.fromkeys(RunStatus, 0)
    for status, count in db.execute(stmt):
        counts[status] = count
    return counts
