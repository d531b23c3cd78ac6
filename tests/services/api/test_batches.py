from __future__ import annotations

from services.db import capture, runs
from services.db.engine import session_scope
from services.db.enums import StepStatus, TrialStatus
from services.db.tables import Run, Trial
from services.queue_contract import RecordingDispatcher
from tests.services.api.factory import API, Account, Api


def _batch(api: Api, who: Account, body: dict):
    return api.client.post(f"{API}/batches", json=body, headers=who.headers)


def _finish(database_url: str, run_id: int) -> None:
    """Play the worker: run every step, record the enhancer 'auto' ran, and finish the run
    and its trial."""
    with session_scope(database_url) as db:
        run = db.get_one(Run, run_id)
        run.model_versions = {"enhancer": {"name": "opencap-v0.3", "version": "0.3"}}
        trial = db.get_one(Trial, run.trial_id)
        capture.set_trial_status(db, trial, TrialStatus.PROCESSING)
        runs.start_run(db, run, worker="w")
        for step in run.steps:
            runs.update_step(db, run_id=run_id, name=step.name, status=StepStatus.DONE)
        runs.finish_run(db, run)
        capture.set_trial_status(db, trial, TrialStatus.DONE)


def test_batch_over_ten_trials(
    api: Api, alice: Account, dispatcher: RecordingDispatcher, database_url: str
) -> None:
    sessions = [api.session(alice) for _ in range(2)]
    trial_ids = [api.uploaded_trial(alice, sessions[i % 2]["id"], name=f"t{i}") for i in range(10)]
    first_runs = []
    for trial_id in trial_ids:
        run = api.ok(
            api.client.post(f"{API}/trials/{trial_id}/process", headers=alice.headers), 202
        )
        _finish(database_url, run["id"])
        first_runs.append(run["id"])
    dispatcher.run_ids.clear()

    created = api.ok(
        _batch(
            api,
            alice,
            {
                "filter": {
                    "session_ids": [s["id"] for s in sessions],
                    "enhancer": "opencap-v0.3",  # what the first runs' 'auto' ran
                },
                "settings": {"filter": {"cutoff_hz": 6.0}},
            },
        ),
        201,
    )
    assert created["run_count"] == 10 and created["skipped"] == []
    assert created["counts"] == {"queued": 10, "running": 0, "done": 0, "failed": 0}
    assert created["filter"]["session_ids"] == [s["id"] for s in sessions]
    assert created["settings"] == {"filter": {"cutoff_hz": 6.0}}
    assert len(dispatcher.run_ids) == 10

    with session_scope(database_url) as db:
        new_runs = list(db.query(Run).filter(Run.batch_id == created["id"]))
        assert sorted(r.trial_id for r in new_runs) == sorted(trial_ids)
        assert all(r.settings["filter"]["cutoff_hz"] == 6.0 for r in new_runs)
        assert all(db.get(Run, old) is not None for old in first_runs)  # old runs kept
        currents = {db.get_one(Trial, t).current_run_id for t in trial_ids}
        assert currents == {r.id for r in new_runs}  # made current at once
    for trial_id in trial_ids:
        page = api.ok(api.client.get(f"{API}/trials/{trial_id}/runs", headers=alice.headers))
        assert page["count"] == 2

    _finish(database_url, new_runs[0].id)
    shown = api.ok(api.client.get(f"{API}/batches/{created['id']}", headers=alice.headers))
    assert shown["counts"] == {"queued": 9, "running": 0, "done": 1, "failed": 0}
    in_batch = api.ok(
        api.client.get(f"{API}/runs?batch_id={created['id']}&status=done", headers=alice.headers)
    )
    assert in_batch["count"] == 1 and in_batch["data"][0]["id"] == new_runs[0].id
    all_runs = api.ok(api.client.get(f"{API}/runs?limit=500", headers=alice.headers))
    assert all_runs["count"] == 20
    listed = api.ok(api.client.get(f"{API}/batches", headers=alice.headers))
    assert listed["count"] == 1 and listed["data"][0]["run_count"] == 10

    # Trials still queued are skipped; with nothing left to queue the batch is refused.
    busy = [t for t in trial_ids if t != new_runs[0].trial_id][:2]
    again = _batch(api, alice, {"filter": {"trial_ids": busy}})
    assert again.status_code == 422 and "already queued" in again.json()["detail"]["message"]


def test_batch_filters_and_skips(api: Api, alice: Account, bob: Account) -> None:
    session = api.session(alice)
    ready = api.uploaded_trial(alice, session["id"], name="ready")
    bare = api.trial(alice, session["id"], name="bare")["id"]
    created = api.ok(_batch(api, alice, {"filter": {"session_ids": [session["id"]]}}), 201)
    assert created["run_count"] == 1
    assert [s["trial_id"] for s in created["skipped"]] == [bare]
    assert "no upload" in created["skipped"][0]["reason"]
    assert ready != bare

    assert _batch(api, alice, {"filter": {}}).status_code == 422
    never = _batch(api, alice, {"filter": {"enhancer": "retired-v0"}})
    assert never.status_code == 422 and never.json()["detail"]["field"] == "filter"
    bad = _batch(
        api, alice, {"filter": {"trial_ids": [ready]}, "settings": {"enhancer": {"model": "zzz"}}}
    )
    assert bad.status_code == 422 and bad.json()["detail"]["field"] == "settings.enhancer.model"
    naive = _batch(api, alice, {"filter": {"created_after": "2024-01-01T00:00:00"}})
    assert naive.status_code == 422

    theirs = _batch(api, bob, {"filter": {"session_ids": [session["id"]]}})
    assert theirs.status_code == 404 and theirs.json()["detail"]["field"] == "filter.session_ids"
    all_users = _batch(api, bob, {"filter": {"trial_ids": [ready]}, "all_users": True})
    assert all_users.status_code == 403 and all_users.json()["detail"]["field"] == "all_users"
    assert api.client.get(f"{API}/batches?all_users=true", headers=bob.headers).status_code == 403


def test_admins_batch_across_users(api: Api, alice: Account, bob: Account) -> None:
    admin = api.account(admin=True)
    a = api.uploaded_trial(alice, api.session(alice)["id"])
    b = api.uploaded_trial(bob, api.session(bob)["id"])
    created = api.ok(_batch(api, admin, {"filter": {"trial_ids": [a, b]}, "all_users": True}), 201)
    assert created["run_count"] == 2 and created["owner_id"] == admin.id
    assert created["filter"]["all_users"] is True
    shown = api.client.get(f"{API}/batches/{created['id']}", headers=admin.headers)
    assert shown.status_code == 200
    assert (
        api.client.get(f"{API}/batches/{created['id']}", headers=alice.headers).status_code == 404
    )
    everyone = api.ok(api.client.get(f"{API}/batches?all_users=true", headers=admin.headers))
    assert created["id"] in {b["id"] for b in everyone["data"]}
    # Without all_users an admin is an ordinary owner.
    own_only = _batch(api, admin, {"filter": {"trial_ids": [a]}})
    assert own_only.status_code == 404
