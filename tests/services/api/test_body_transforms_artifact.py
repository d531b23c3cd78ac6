"""The ik step's kinematics_bodies.json, stored as a ``body_transforms`` artifact, downloads
as JSON (the dashboard's skeleton reads it)."""

from __future__ import annotations

from services.db import artifacts
from services.db.engine import session_scope
from services.db.enums import ArtifactKind, StepName
from services.db.tables import Trial
from services.storage import LocalArtifactStore, artifact_key
from tests.services.api.factory import API, Account, Api


def test_body_transforms_download_as_json(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"], name="walk")
    api.ok(api.client.post(f"{API}/trials/{trial_id}/process", headers=alice.headers), 202)
    body = b'{"schema":1,"bodies":[]}\n'
    with session_scope(database_url) as db:
        trial = db.get_one(Trial, trial_id)
        kind = ArtifactKind.BODY_TRANSFORMS
        key = artifact_key(trial.session_id, trial.id, trial.current_run_id, kind)
        stored = store.put_stream(key, [body])
        row = artifacts.upsert_artifact(
            db,
            run_id=trial.current_run_id,
            step=StepName.IK,
            kind=kind,
            storage_key=key,
            size_bytes=stored.size,
            sha256=stored.sha256,
        )
        artifact_id, run_id = row.id, trial.current_run_id
    response = api.client.get(f"{API}/artifacts/{artifact_id}/download", headers=alice.headers)
    assert response.status_code == 200 and response.content == body
    assert response.headers["content-type"] == "application/json"
    assert response.headers["content-disposition"].endswith(f'run{run_id}_body_transforms.json"')
