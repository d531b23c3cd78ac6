"""The reads dashboards poll, as plain rows (services.db.driver_sql): a run with its steps, a
trial's runs, the user's sessions, each in as few statements as the rows allow.

The first statement of each also checks that the request's token is still live, so that a
revoked token is refused on its next request: a function answers None when the token is not
live, the row is not the owner's, or (for a page) there is no row, which all leave the answer
to the ORM path (401, 404, an empty page). Pages are the first 100 rows, newest first, with
the count of all rows: what the list routes answer with no query parameters
(services.db.runs.list_runs, services.db.capture.list_sessions).
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Connection, Select, bindparam, exists, func, select

from services.db.driver_sql import DriverQuery
from services.db.tables import ApiToken, CaptureSession, Run, RunStep, Trial

#: The page size of a list route called with no `limit`.
DEFAULT_LIMIT = 100

Row = dict[str, Any]

_TOKEN_LIVE = exists().where(ApiToken.id == bindparam("token_id"), ApiToken.revoked_at.is_(None))
#: The count of all the rows a page's filters match, on each row (as services.db.paging).
_TOTAL = func.count().over().label("total")

_LIVE = DriverQuery(select(ApiToken.id).where(_TOKEN_LIVE))


def _owned_runs(*extra: Any) -> Select[Any]:
    """Runs (with ``extra`` columns) of sessions the owner has, while the token is live."""
    return (
        select(*Run.__table__.columns, *extra)
        .join(Trial, Run.trial_id == Trial.id)
        .join(CaptureSession, Trial.session_id == CaptureSession.id)
        .where(CaptureSession.owner_id == bindparam("owner_id"), _TOKEN_LIVE)
    )


_OWNED_RUN = DriverQuery(_owned_runs().where(Run.id == bindparam("run_id")))
_STEPS_OF_RUN = DriverQuery(
    select(*RunStep.__table__.columns)
    .where(RunStep.run_id == bindparam("run_id"))
    .order_by(RunStep.id)
)
_NEWEST_FIRST = (Run.created_at.desc(), Run.id.desc())
_TRIAL_RUNS = DriverQuery(
    _owned_runs(_TOTAL)
    .where(Run.trial_id == bindparam("trial_id"))
    .order_by(*_NEWEST_FIRST)
    .limit(DEFAULT_LIMIT)
)
_STEPS_OF_TRIAL_RUNS = DriverQuery(
    select(*RunStep.__table__.columns)
    .where(
        RunStep.run_id.in_(
            select(Run.id)
            .where(Run.trial_id == bindparam("trial_id"))
            .order_by(*_NEWEST_FIRST)
            .limit(DEFAULT_LIMIT)
            .scalar_subquery()
        )
    )
    .order_by(RunStep.run_id, RunStep.id)
)
_SESSIONS = DriverQuery(
    select(*CaptureSession.__table__.columns, _TOTAL)
    .where(CaptureSession.owner_id == bindparam("owner_id"), _TOKEN_LIVE)
    .order_by(CaptureSession.created_at.desc(), CaptureSession.id.desc())
    .limit(DEFAULT_LIMIT)
)


def token_live(conn: Connection, token_id: int) -> bool:
    return bool(_LIVE.rows(conn, {"token_id": token_id}))


def owned_run(conn: Connection, token_id: int, owner_id: int, run_id: int) -> Row | None:
    """The run, its `steps` in order."""
    found = _OWNED_RUN.rows(conn, {"run_id": run_id, "owner_id": owner_id, "token_id": token_id})
    if not found:
        return None
    run = found[0]
    run["steps"] = _STEPS_OF_RUN.rows(conn, {"run_id": run_id})
    return run


def _page(rows: list[Row]) -> tuple[list[Row], int]:
    total = rows[0]["total"]
    for row in rows:
        del row["total"]
    return rows, total


def trial_runs(
    conn: Connection, token_id: int, owner_id: int, trial_id: int
) -> tuple[list[Row], int] | None:
    """The trial's first page of runs, each with its steps, and the count of all its runs."""
    params = {"trial_id": trial_id, "owner_id": owner_id, "token_id": token_id}
    found = _TRIAL_RUNS.rows(conn, params)
    if not found:
        return None
    steps: dict[int, list[Row]] = {run["id"]: [] for run in found}
    for step in _STEPS_OF_TRIAL_RUNS.rows(conn, {"trial_id": trial_id}):
        steps[step["run_id"]].append(step)
    for run in found:
        run["steps"] = steps[run["id"]]
    return _page(found)


def sessions(conn: Connection, token_id: int, owner_id: int) -> tuple[list[Row], int] | None:
    """The user's first page of sessions and the count of all of them."""
    found = _SESSIONS.rows(conn, {"owner_id": owner_id, "token_id": token_id})
    return _page(found) if found else None
