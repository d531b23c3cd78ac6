from __future__ import annotations

from datetime import UTC, datetime, timedelta

from services.db import capture
from services.db.engine import session_scope
from services.db.enums import TrialStatus
from services.db.tables import Trial
from tests.services.api.factory import API, Account, Api, calibration_doc


def test_subject_crud_and_paging(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    made = [api.subject(alice, name=f"S{i:02d}") for i in range(5)]
    page = api.ok(c.get(f"{API}/subjects?skip=1&limit=2", headers=h))
    assert page["count"] == 5 and len(page["data"]) == 2
    assert [s["name"] for s in page["data"]] == ["S03", "S02"]  # newest first

    sid = made[0]["id"]
    patched = api.ok(c.patch(f"{API}/subjects/{sid}", json={"mass_kg": 72.5}, headers=h))
    assert (patched["mass_kg"], patched["height_m"]) == (72.5, 1.75)
    bad = c.patch(f"{API}/subjects/{sid}", json={"height_m": 4.0}, headers=h)
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][-1] == "height_m"
    missing = c.post(f"{API}/subjects", json={"name": "x"}, headers=h)
    assert missing.status_code == 422 and missing.json()["detail"][0]["loc"][-1] == "mass_kg"
    # No height: the pipeline estimates it from each run's keypoints.
    auto = api.ok(c.post(f"{API}/subjects", json={"name": "auto", "mass_kg": 70}, headers=h), 201)
    assert auto["height_m"] is None
    assert api.ok(c.get(f"{API}/subjects/{auto['id']}", headers=h))["height_m"] is None
    given = api.ok(c.patch(f"{API}/subjects/{auto['id']}", json={"height_m": 1.8}, headers=h))
    assert given["height_m"] == 1.8
    nul = c.post(
        f"{API}/subjects", json={"name": "a\u0000b", "height_m": 1.7, "mass_kg": 60}, headers=h
    )
    assert nul.status_code == 422

    assert c.delete(f"{API}/subjects/{sid}", headers=h).status_code == 204
    assert c.get(f"{API}/subjects/{sid}", headers=h).status_code == 404
    for query in ("skip=-1", "limit=0", "limit=501"):
        assert c.get(f"{API}/subjects?{query}", headers=h).status_code == 422


def test_subject_with_sessions_cannot_be_deleted(api: Api, alice: Account) -> None:
    session = api.session(alice)
    response = api.client.delete(f"{API}/subjects/{session['subject_id']}", headers=alice.headers)
    assert response.status_code == 409 and response.json()["detail"]["field"] == "subject_id"


def test_session_calibration_is_validated(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    session = api.session(alice)
    assert session["cameras"] == ["cam0", "cam1"]

    broken = calibration_doc()
    broken["cameras"][1]["K"] = [[1, 0], [0, 1]]
    response = c.post(
        f"{API}/sessions",
        json={"subject_id": session["subject_id"], "calibration": broken},
        headers=h,
    )
    assert response.status_code == 422
    loc = response.json()["detail"][0]["loc"]
    assert loc[:5] == ["body", "calibration", "cameras", 1, "K"]

    rotated = calibration_doc()
    rotated["cameras"][0]["R"] = [[1, 0, 0], [0, 1, 0], [0, 0, -1]]  # in bounds, a reflection
    response = c.patch(f"{API}/sessions/{session['id']}", json={"calibration": rotated}, headers=h)
    assert response.status_code == 422
    assert "'cam0'" in response.json()["detail"]["message"]
    assert "'R'" in response.json()["detail"]["message"]
    not_ours = c.patch(f"{API}/sessions/{session['id']}", json={"calibration": {"a": 1}}, headers=h)
    assert not_ours.status_code == 422

    three = calibration_doc(("a", "b", "c"))
    patched = api.ok(
        c.patch(f"{API}/sessions/{session['id']}", json={"calibration": three}, headers=h)
    )
    assert patched["cameras"] == ["a", "b", "c"]
    no_subject = c.post(f"{API}/sessions", json={"subject_id": 2**31 - 1}, headers=h)
    assert no_subject.status_code == 404 and no_subject.json()["detail"]["field"] == "subject_id"
    too_big = c.get(f"{API}/sessions/{2**40}", headers=h)
    assert too_big.status_code == 422


def test_session_list_filters_by_date(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    before = datetime.now(UTC) - timedelta(seconds=1)
    first = api.session(alice)
    later = datetime.now(UTC) + timedelta(hours=1)
    page = api.ok(c.get(f"{API}/sessions", params={"created_after": before.isoformat()}, headers=h))
    assert [s["id"] for s in page["data"]] == [first["id"]]
    page = api.ok(c.get(f"{API}/sessions", params={"created_after": later.isoformat()}, headers=h))
    assert page == {"data": [], "count": 0}
    naive = c.get(f"{API}/sessions", params={"created_after": "2024-05-01T00:00:00"}, headers=h)
    assert naive.status_code == 422 and naive.json()["detail"]["field"] == "created_after"
    reversed_ = c.get(
        f"{API}/sessions",
        params={"created_after": later.isoformat(), "created_before": before.isoformat()},
        headers=h,
    )
    # A range that ends before it starts is allowed by the spec, and empty.
    assert api.ok(reversed_) == {"data": [], "count": 0}


def test_trial_crud_filters_and_delete(api: Api, alice: Account, database_url: str) -> None:
    c, h = api.client, alice.headers
    session = api.session(alice)
    static = api.trial(alice, session["id"], name="static", kind="static")
    walks = [api.trial(alice, session["id"], name=f"walk{i}") for i in range(3)]
    assert static["status"] == "created" and static["current_run_id"] is None
    with session_scope(database_url) as db:
        capture.set_trial_status(db, db.get_one(Trial, walks[0]["id"]), TrialStatus.UPLOADED)

    def ids(**params: object) -> list[int]:
        page = api.ok(
            c.get(f"{API}/trials", params={"session_id": session["id"], **params}, headers=h)
        )
        assert page["count"] == len(page["data"])
        return sorted(t["id"] for t in page["data"])

    assert ids() == sorted([static["id"], *(w["id"] for w in walks)])
    assert ids(kind="static") == [static["id"]]
    assert ids(status="uploaded") == [walks[0]["id"]]
    assert len(ids(created_before=datetime.now(UTC).isoformat())) == 4
    assert ids(created_after=datetime.now(UTC).isoformat()) == []
    assert c.get(f"{API}/trials?status=bogus", headers=h).status_code == 422
    paged = api.ok(
        c.get(f"{API}/trials", params={"session_id": session["id"], "limit": 1}, headers=h)
    )
    assert paged["count"] == 4 and len(paged["data"]) == 1

    renamed = api.ok(c.patch(f"{API}/trials/{static['id']}", json={"name": " neutral "}, headers=h))
    assert renamed["name"] == "neutral"
    blank = c.patch(f"{API}/trials/{static['id']}", json={"name": "  "}, headers=h)
    assert blank.status_code == 422 and blank.json()["detail"][0]["loc"] == ["body", "name"]
    bad_kind = c.post(
        f"{API}/trials", json={"session_id": session["id"], "name": "x", "kind": "jump"}, headers=h
    )
    assert bad_kind.status_code == 422

    assert c.delete(f"{API}/trials/{walks[1]['id']}", headers=h).status_code == 204
    assert c.get(f"{API}/trials/{walks[1]['id']}", headers=h).status_code == 404
    assert c.delete(f"{API}/sessions/{session['id']}", headers=h).status_code == 204
    assert c.get(f"{API}/trials/{static['id']}", headers=h).status_code == 404
    assert (
        api.ok(c.get(f"{API}/trials", params={"session_id": session["id"]}, headers=h))["count"]
        == 0
    )
