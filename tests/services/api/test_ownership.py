"""A user sees and changes only their own data: another user's ids answer 404, always."""

from __future__ import annotations

from services.db import artifacts
from services.db.engine import session_scope
from services.db.enums import ArtifactKind, StepName
from services.db.tables import Trial
from services.storage import LocalArtifactStore, artifact_key
from tests.services.api.factory import API, Account, Api


def test_other_users_ids_answer_404_everywhere(
    api: Api, alice: Account, bob: Account, store: LocalArtifactStore, database_url: str
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    run = api.ok(api.client.post(f"{API}/trials/{trial_id}/process", headers=alice.headers), 202)
    with session_scope(database_url) as db:
        trial = db.get_one(Trial, trial_id)
        key = artifact_key(trial.session_id, trial.id, run["id"], ArtifactKind.REPORT_JSON)
        stored = store.put_stream(key, [b"{}"])
        artifact = artifacts.upsert_artifact(
            db,
            run_id=run["id"],
            step=StepName.IK,
            kind=ArtifactKind.REPORT_JSON,
            storage_key=key,
            size_bytes=stored.size,
            sha256=stored.sha256,
        )
    sid, subj, tid, rid, aid = (
        session["id"],
        session["subject_id"],
        trial_id,
        run["id"],
        artifact.id,
    )
    requests = [
        ("GET", f"/subjects/{subj}", None),
        ("PATCH", f"/subjects/{subj}", {"name": "x"}),
        ("DELETE", f"/subjects/{subj}", None),
        ("GET", f"/sessions/{sid}", None),
        ("PATCH", f"/sessions/{sid}", {"calibration": session["calibration"]}),
        ("DELETE", f"/sessions/{sid}", None),
        ("GET", f"/sessions/{sid}/download", None),
        ("POST", f"/sessions/{sid}/process", None),
        ("GET", f"/trials/{tid}", None),
        ("PATCH", f"/trials/{tid}", {"name": "x"}),
        ("DELETE", f"/trials/{tid}", None),
        ("GET", f"/trials/{tid}/uploads", None),
        ("POST", f"/trials/{tid}/process", None),
        ("GET", f"/trials/{tid}/runs", None),
        ("GET", f"/runs/{rid}", None),
        ("POST", f"/runs/{rid}/retry", None),
        ("GET", f"/runs/{rid}/artifacts", None),
        ("GET", f"/artifacts/{aid}", None),
        ("GET", f"/artifacts/{aid}/download", None),
    ]
    for method, path, body in requests:
        response = api.client.request(method, f"{API}{path}", json=body, headers=bob.headers)
        assert response.status_code == 404, (method, path, response.text)
        assert response.json()["detail"]["field"].endswith("_id"), path
    upload = api.upload(bob, tid, "cam0", b"x", filename="a.npz")
    assert upload.status_code == 404
    trial_in_their_session = api.client.post(
        f"{API}/trials",
        json={"session_id": sid, "name": "x", "kind": "static"},
        headers=bob.headers,
    )
    assert trial_in_their_session.status_code == 404
    session_for_their_subject = api.client.post(
        f"{API}/sessions", json={"subject_id": subj}, headers=bob.headers
    )
    assert session_for_their_subject.status_code == 404

    # Lists never show the other user's rows.
    for path in ("/subjects", "/sessions", "/trials", "/runs", "/batches"):
        assert api.ok(api.client.get(f"{API}{path}", headers=bob.headers))["count"] == 0
    # And nothing of Alice's changed.
    assert api.ok(api.client.get(f"{API}/trials/{tid}", headers=alice.headers))["name"] == "walk"
    assert (
        api.client.get(f"{API}/artifacts/{aid}/download", headers=alice.headers).status_code == 200
    )


def test_other_users_batch_answers_404(api: Api, alice: Account, bob: Account) -> None:
    trial_id = api.uploaded_trial(alice, api.session(alice)["id"])
    batch = api.ok(
        api.client.post(
            f"{API}/batches", json={"filter": {"trial_ids": [trial_id]}}, headers=alice.headers
        ),
        201,
    )
    response = api.client.get(f"{API}/batches/{batch['id']}", headers=bob.headers)
    assert response.status_code == 404 and response.json()["detail"]["field"] == "batch_id"
