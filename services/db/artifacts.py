"""Artifacts: the files a run's steps write, one row per (run, kind, storage key)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from services.db.base import utcnow
from services.db.enums import ArtifactKind, StepName
from services.db.errors import FieldValidationError
from services.db.tables import Artifact


def upsert_artifact(
    db: Session,
    *,
    run_id: int,
    step: StepName,
    kind: ArtifactKind,
    storage_key: str,
    size_bytes: int,
    sha256: str,
) -> Artifact:
    """Insert the artifact, or update the row a previous attempt of the step wrote.

    One INSERT .. ON CONFLICT statement, so two workers finishing the same step at once
    still leave a single row.
    """
    if size_bytes < 0:
        raise FieldValidationError("size_bytes", f"must be >= 0, got {size_bytes}")
    if len(sha256) != 64:
        raise FieldValidationError("sha256", "must be 64 hex digits")
    dialect = db.get_bind().dialect.name
    if dialect == "postgresql":
        insert = postgresql.insert
    elif dialect == "sqlite":
        insert = sqlite.insert
    else:
        raise NotImplementedError(f"upsert_artifact supports sqlite and postgresql, not {dialect}")
    values = {
        "run_id": run_id,
        "step": step,
        "kind": kind,
        "storage_key": storage_key,
        "size_bytes": size_bytes,
        "sha256": sha256,
        "created_at": utcnow(),
    }
    stmt = insert(Artifact).values(**values)
    stmt = stmt.on_conflict_do_update(
        index_elements=[Artifact.run_id, Artifact.kind, Artifact.storage_key],
        set_={
            "step": stmt.excluded.step,
            "size_bytes": stmt.excluded.size_bytes,
            "sha256": stmt.excluded.sha256,
            "created_at": stmt.excluded.created_at,
        },
    )
    # populate_existing: refresh an Artifact this session already holds for the same row.
    artifact = db.scalars(
        stmt.returning(Artifact), execution_options={"populate_existing": True}
    ).one()
    return artifact


def list_artifacts(db: Session, *, run_id: int) -> list[Artifact]:
    stmt = select(Artifact).where(Artifact.run_id == run_id).order_by(Artifact.kind, Artifact.id)
    return list(db.scalars(stmt))
