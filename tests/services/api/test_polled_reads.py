"""The polled GETs' own path (services.api.polled_reads) answers what FastAPI's routes answer,
byte for byte, and leaves every other case to them."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from sqlalchemy import Select, select, update

from services.api import polled_reads
from services.db import accounts, capture, runs
from services.db.engine import session_scope
from services.db.enums import StepName, StepStatus
from services.db.tables import ApiToken, Run, Trial
from tests.services.api.factory import API, Account, Api


@pytest.fixture
def served(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[bool]]:
    """One entry per request the polled path read for: True if it answered it."""
    outcomes: list[bool] = []
    read = polled_reads.PolledReads._read

    def spy(self: polled_reads.PolledReads, *args: Any) -> bytes | None:
        body = read(self, *args)
        outcomes.append(body is not None)
        return body

    monkeypatch.setattr(polled_reads.PolledReads, "_read", spy)
    yield outcomes


def _runs(api: Api, who: Account) -> tuple[int, int]:
    """A session with a trial holding two runs (one failed mid-way), and a bare session."""
    session = api.session(who)
    trial_id = api.trial(who, session["id"])["id"]
    settings = {"ik": {"tolerance": 1e-7, "name": "squat é ✓"}, "fps": 59.94, "big": 1e16}
    with session_scope(api.database_url) as db:
        trial = db.get_one(Trial, trial_id)
        capture.create_session(db, owner_id=who.id, subject_id=session["subject_id"])
        first = runs.create_run(
            db, trial, pipeline_version="t", model_versions={"enhancer": "v"}, settings=settings
        )
        runs.start_run(db, first, worker="w/1")
        runs.update_step(db, run_id=first.id, name=StepName.POSE, status=StepStatus.RUNNING)
        runs.update_step(
            db, run_id=first.id, name=StepName.POSE, status=StepStatus.DONE, seconds=1.25
        )
        runs.update_step(db, run_id=first.id, name=StepName.SYNC, status=StepStatus.RUNNING)
        runs.update_step(
            db,
            run_id=first.id,
            name=StepName.SYNC,
            status=StepStatus.FAILED,
            error_type="SyncError",
            error_message="cam1: ü",
        )
        runs.finish_run(db, first, error_type="SyncError", error_message="cam1: ü")
        second = runs.create_run(db, trial, pipeline_version="t", model_versions={}, settings={})
        return trial_id, second.id


def select_token(user_id: int) -> Select[tuple[ApiToken]]:
    return select(ApiToken).where(ApiToken.user_id == user_id)


def _paths(trial_id: int, run_id: int) -> list[str]:
    return [
        f"{API}/runs/{run_id}",
        f"{API}/runs/{run_id - 1}",
        f"{API}/trials/{trial_id}/runs",
        f"{API}/sessions",
        f"{API}/users/me",
    ]


def test_bodies_are_fastapis_own(api: Api, alice: Account, served: list[bool]) -> None:
    trial_id, run_id = _runs(api, alice)
    api.ok(api.client.get(f"{API}/users/me", headers=alice.headers))  # caches the token
    for path in _paths(trial_id, run_id):
        served.clear()
        fast = api.client.get(path, headers=alice.headers)
        assert served == [True], path
        # A query string FastAPI ignores sends the same request down FastAPI's own path.
        routed = api.client.get(f"{path}?ignored=1", headers=alice.headers)
        assert served == [True], path
        assert (fast.status_code, routed.status_code) == (200, 200)
        assert fast.content == routed.content, path
        assert fast.headers == routed.headers, path
    body = api.ok(api.client.get(f"{API}/trials/{trial_id}/runs", headers=alice.headers))
    assert body["count"] == 2 and [r["id"] for r in body["data"]] == [run_id, run_id - 1]
    failed = body["data"][1]
    assert failed["settings"]["ik"]["tolerance"] == 1e-7 and failed["error_message"] == "cam1: ü"
    assert [s["status"] for s in failed["steps"][:2]] == ["done", "failed"]


def test_what_it_does_not_serve_fastapi_answers(
    api: Api, alice: Account, bob: Account, served: list[bool]
) -> None:
    trial_id, run_id = _runs(api, alice)
    api.ok(api.client.get(f"{API}/users/me", headers=bob.headers))
    for path in _paths(trial_id, run_id)[:3]:  # not bob's: 404 as ever
        served.clear()
        response = api.client.get(path, headers=bob.headers)
        assert (response.status_code, served) == (404, [False]), path
    session = api.session(bob)
    bare = api.trial(bob, session["id"])["id"]
    empty = api.ok(api.client.get(f"{API}/trials/{bare}/runs", headers=bob.headers))
    assert empty == {"data": [], "count": 0}
    unknown = api.client.get(f"{API}/runs/{run_id}", headers={"Authorization": "Bearer mf_x"})
    assert unknown.status_code == 401


@pytest.mark.parametrize("route", range(5))
def test_a_revoked_token_is_refused_on_its_next_request(
    api: Api, alice: Account, route: int
) -> None:
    path = _paths(*_runs(api, alice))[route]
    api.ok(api.client.get(path, headers=alice.headers))
    with session_scope(api.database_url) as db:
        token = db.scalars(select_token(alice.id)).one()
        accounts.revoke_token(db, user_id=alice.id, token_id=token.id)
    assert api.client.get(path, headers=alice.headers).status_code == 401


def test_a_token_due_its_touch_is_touched(api: Api, alice: Account, served: list[bool]) -> None:
    trial_id, run_id = _runs(api, alice)
    api.ok(api.client.get(f"{API}/runs/{run_id}", headers=alice.headers))
    with session_scope(api.database_url) as db:
        db.execute(update(ApiToken).values(last_used_at=None).where(ApiToken.user_id == alice.id))
        db.execute(update(Run).where(Run.id == run_id).values(worker="w/2"))
    cache = api.client.app.state.token_cache
    cache.touched(accounts.hash_token(alice.token), None)  # as if a minute had passed
    served.clear()
    body = api.ok(api.client.get(f"{API}/runs/{run_id}", headers=alice.headers))
    assert served == [] and body["worker"] == "w/2"  # FastAPI's path, which touches
    with session_scope(api.database_url) as db:
        assert db.scalars(select_token(alice.id)).one().last_used_at is not None
    api.ok(api.client.get(f"{API}/runs/{run_id}", headers=alice.headers))
    assert served == [True]
