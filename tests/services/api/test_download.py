from __future__ import annotations

import io
import json
import zipfile

from services.db import artifacts
from services.db.engine import session_scope
from services.db.enums import ArtifactKind, StepName
from services.db.tables import Trial
from services.storage import LocalArtifactStore, artifact_key
from tests.services.api.factory import API, Account, Api

STEP_OF = {
    ArtifactKind.MARKERS_TRC: StepName.ENHANCEMENT,
    ArtifactKind.MARKERS_C3D: StepName.ENHANCEMENT,
    ArtifactKind.KEYPOINTS_TRC: StepName.TRIANGULATION,
    ArtifactKind.SCALED_OSIM: StepName.SCALING,
    ArtifactKind.KINEMATICS_MOT: StepName.IK,
    ArtifactKind.REPORT_JSON: StepName.IK,
}


def _seed(
    database_url: str, store: LocalArtifactStore, trial_id: int, kinds: list[ArtifactKind]
) -> dict[ArtifactKind, int]:
    """Write artifacts for the trial's current run straight through the store."""
    ids = {}
    with session_scope(database_url) as db:
        trial = db.get_one(Trial, trial_id)
        for kind in kinds:
            key = artifact_key(trial.session_id, trial.id, trial.current_run_id, kind)
            stored = store.put_stream(key, [f"{trial.name}:{kind.value}\n".encode()])
            row = artifacts.upsert_artifact(
                db,
                run_id=trial.current_run_id,
                step=STEP_OF[kind],
                kind=kind,
                storage_key=key,
                size_bytes=stored.size,
                sha256=stored.sha256,
            )
            ids[kind] = row.id
    return ids


def _current_run(api: Api, who: Account, trial_id: int) -> int:
    run = api.ok(api.client.post(f"{API}/trials/{trial_id}/process", headers=who.headers), 202)
    return run["id"]


def test_session_zip_has_opencap_layout(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    session = api.session(alice)
    static = api.uploaded_trial(alice, session["id"], name="static1")
    walk = api.uploaded_trial(alice, session["id"], name="walk 1/../x")
    idle = api.trial(alice, session["id"], name="never processed")["id"]
    for trial_id in (static, walk):
        _current_run(api, alice, trial_id)
    _seed(
        database_url,
        store,
        static,
        [ArtifactKind.MARKERS_TRC, ArtifactKind.SCALED_OSIM, ArtifactKind.REPORT_JSON],
    )
    walk_ids = _seed(
        database_url,
        store,
        walk,
        [
            ArtifactKind.MARKERS_TRC,
            ArtifactKind.MARKERS_C3D,
            ArtifactKind.KEYPOINTS_TRC,
            ArtifactKind.KINEMATICS_MOT,
            ArtifactKind.REPORT_JSON,
        ],
    )

    response = api.client.get(f"{API}/sessions/{session['id']}/download", headers=alice.headers)
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/zip"
    assert f"session_{session['id']}.zip" in response.headers["content-disposition"]
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    assert archive.testzip() is None
    assert sorted(archive.namelist()) == [
        "CalibrationData/calibration.json",
        "MarkerData/static1.trc",
        "MarkerData/walk_1_.._x.c3d",
        "MarkerData/walk_1_.._x.trc",
        "MarkerData/walk_1_.._x_keypoints.trc",
        "OpenSimData/Kinematics/walk_1_.._x.mot",
        "OpenSimData/Model/static1_scaled.osim",
        "Reports/static1_report.json",
        "Reports/walk_1_.._x_report.json",
        "manifest.json",
    ]
    assert all(".." not in name.split("/") for name in archive.namelist())
    assert archive.read("MarkerData/static1.trc") == b"static1:markers_trc\n"
    calibration = json.loads(archive.read("CalibrationData/calibration.json"))
    assert [c["name"] for c in calibration["cameras"]] == ["cam0", "cam1"]
    manifest = json.loads(archive.read("manifest.json"))
    assert {t["id"] for t in manifest["trials"]} == {static, walk, idle}
    assert manifest["missing"] == []
    c3d = api.client.get(
        f"{API}/artifacts/{walk_ids[ArtifactKind.MARKERS_C3D]}/download", headers=alice.headers
    )
    assert c3d.status_code == 200 and c3d.content == archive.read("MarkerData/walk_1_.._x.c3d")
    assert c3d.headers["content-type"] == "application/octet-stream"
    assert c3d.headers["content-disposition"].endswith('_markers_c3d.c3d"')


def test_artifact_list_and_download(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"], name="walk")
    run_id = _current_run(api, alice, trial_id)
    ids = _seed(database_url, store, trial_id, [ArtifactKind.KINEMATICS_MOT])
    listed = api.ok(api.client.get(f"{API}/runs/{run_id}/artifacts", headers=alice.headers))
    assert listed["count"] == 1 and listed["data"][0]["kind"] == "kinematics_mot"
    artifact_id = ids[ArtifactKind.KINEMATICS_MOT]
    meta = api.ok(api.client.get(f"{API}/artifacts/{artifact_id}", headers=alice.headers))
    assert meta["run_id"] == run_id
    response = api.client.get(f"{API}/artifacts/{artifact_id}/download", headers=alice.headers)
    assert response.status_code == 200 and response.content == b"walk:kinematics_mot\n"
    assert f"run{run_id}_kinematics_mot.mot" in response.headers["content-disposition"]

    with session_scope(database_url) as db:
        trial = db.get_one(Trial, trial_id)
        store.delete(artifact_key(trial.session_id, trial_id, run_id, ArtifactKind.KINEMATICS_MOT))
    gone = api.client.get(f"{API}/artifacts/{artifact_id}/download", headers=alice.headers)
    assert gone.status_code == 404 and gone.json()["detail"]["field"] == "artifact_id"
    zipped = api.client.get(f"{API}/sessions/{session['id']}/download", headers=alice.headers)
    manifest = json.loads(zipfile.ZipFile(io.BytesIO(zipped.content)).read("manifest.json"))
    assert manifest["missing"] == ["OpenSimData/Kinematics/walk.mot"]
