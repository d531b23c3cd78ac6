from __future__ import annotations

import hashlib
import io
import os
import zipfile
from pathlib import Path

from sqlalchemy import select

from benchmarks.hostile_inputs import hostile_npzs
from services.db.engine import session_scope
from services.db.tables import Trial, Upload
from services.storage import LocalArtifactStore
from tests.services.api.conftest import MAX_UPLOAD_BYTES
from tests.services.api.factory import (
    API,
    Account,
    Api,
    calibration_doc,
    keypoints_npz_bytes,
    keypoints_zip_bytes,
    stored_files,
    video_bytes,
)


def _uploads(database_url: str, trial_id: int) -> list[Upload]:
    with session_scope(database_url) as db:
        return list(db.scalars(select(Upload).where(Upload.trial_id == trial_id)))


def _trial(api: Api, who: Account) -> dict:
    session = api.session(who)
    return api.trial(who, session["id"])


def test_video_upload_is_probed_hashed_and_completes_the_trial(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str, tmp_path: Path
) -> None:
    trial = _trial(api, alice)
    video = video_bytes(tmp_path, frames=10, fps=10.0)
    first = api.ok(api.upload(alice, trial["id"], "cam0", video, filename="cam0.MP4"), 201)
    assert first["kind"] == "video" and first["filename"] == "cam0.MP4"
    assert (first["fps"], first["frame_count"], first["width"], first["height"]) == (
        10.0,
        10,
        64,
        48,
    )
    assert first["size_bytes"] == len(video)
    assert first["sha256"] == hashlib.sha256(video).hexdigest()
    (row,) = _uploads(database_url, trial["id"])
    assert store.path_for(row.storage_key).read_bytes() == video
    assert row.storage_key.startswith(f"sessions/{trial['session_id']}/trials/{trial['id']}/")
    assert (
        api.ok(api.client.get(f"{API}/trials/{trial['id']}", headers=alice.headers))["status"]
        == "created"
    )

    second = api.upload(alice, trial["id"], "cam1", video_bytes(tmp_path, frames=12))
    assert second.status_code == 201
    trial_now = api.ok(api.client.get(f"{API}/trials/{trial['id']}", headers=alice.headers))
    assert trial_now["status"] == "uploaded"
    listed = api.ok(api.client.get(f"{API}/trials/{trial['id']}/uploads", headers=alice.headers))
    assert [u["camera"] for u in listed["data"]] == ["cam0", "cam1"]

    # Replacing a camera's upload answers 200 and removes the old file.
    old_key = row.storage_key
    replaced = api.upload(alice, trial["id"], "cam0", video_bytes(tmp_path, frames=5))
    assert replaced.status_code == 200 and replaced.json()["frame_count"] == 5
    assert not store.exists(old_key)
    assert len(stored_files(store.root)) == 2


def test_corrupt_and_truncated_videos_leave_nothing(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str, tmp_path: Path
) -> None:
    trial = _trial(api, alice)
    video = video_bytes(tmp_path)
    for content in (os.urandom(4000), video[: len(video) // 2], video[:-200]):
        response = api.upload(alice, trial["id"], "cam0", content, filename="walk.mp4")
        assert response.status_code == 422, response.text
        detail = response.json()["detail"]
        assert detail["field"] == "file" and "walk.mp4" in detail["message"]
    assert _uploads(database_url, trial["id"]) == []
    assert stored_files(store.root) == []


def test_oversize_upload_answers_413_and_leaves_nothing(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    trial = _trial(api, alice)
    big = os.urandom(MAX_UPLOAD_BYTES + 1)
    response = api.upload(alice, trial["id"], "cam0", big)
    assert response.status_code == 413
    assert response.json()["detail"]["field"] == "file"
    # Far over the limit: refused from Content-Length before the body is read.
    huge = api.upload(alice, trial["id"], "cam0", os.urandom(4 * MAX_UPLOAD_BYTES))
    assert huge.status_code == 413
    assert _uploads(database_url, trial["id"]) == []
    assert stored_files(store.root) == []


def test_camera_must_be_in_the_calibration(
    api: Api, alice: Account, store: LocalArtifactStore, tmp_path: Path
) -> None:
    trial = _trial(api, alice)
    response = api.upload(alice, trial["id"], "cam9", video_bytes(tmp_path))
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert (
        detail["field"] == "camera" and "cam0" in detail["message"] and "cam1" in detail["message"]
    )

    subject = api.subject(alice)
    bare = api.ok(
        api.client.post(
            f"{API}/sessions", json={"subject_id": subject["id"]}, headers=alice.headers
        ),
        201,
    )
    uncalibrated = api.trial(alice, bare["id"])
    response = api.upload(alice, uncalibrated["id"], "cam0", video_bytes(tmp_path))
    assert response.status_code == 422 and "no calibration" in response.json()["detail"]["message"]
    assert stored_files(store.root) == []


def test_path_traversal_filenames_are_only_metadata(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str, tmp_path: Path
) -> None:
    trial = _trial(api, alice)
    for camera, name in (("cam0", "../../x.mp4"), ("cam1", "..\\..\\evil\\y.mp4")):
        response = api.upload(alice, trial["id"], camera, video_bytes(tmp_path), filename=name)
        assert response.status_code == 201, response.text
    assert {u.filename for u in _uploads(database_url, trial["id"])} == {"x.mp4", "y.mp4"}
    files = stored_files(store.root)
    assert len(files) == 2 and all(f.is_relative_to(store.root) for f in files)
    assert {f.suffix for f in files} == {".mp4"}
    assert not (tmp_path / "x.mp4").exists() and not (store.root.parent / "x.mp4").exists()


def test_keypoints_kind_from_extension_or_field(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    trial = _trial(api, alice)
    by_ext = api.ok(
        api.upload(alice, trial["id"], "cam0", keypoints_npz_bytes(), filename="k.npz"), 201
    )
    assert by_ext["kind"] == "keypoints" and by_ext["fps"] == 30.0
    assert by_ext["frame_count"] == 5
    by_field = api.ok(
        api.upload(
            alice, trial["id"], "cam1", keypoints_zip_bytes(), filename="blob", kind="keypoints"
        ),
        201,
    )
    assert by_field["kind"] == "keypoints" and by_field["fps"] is None
    # Each is kept as what it is, whatever its name said.
    suffixes = {
        u.camera: u.storage_key.rsplit(".", 1)[1] for u in _uploads(database_url, trial["id"])
    }
    assert suffixes == {"cam0": "npz", "cam1": "zip"}
    unknown = api.upload(alice, trial["id"], "cam0", b"data", filename="blob")
    assert unknown.status_code == 422 and unknown.json()["detail"]["field"] == "kind"
    wrong = api.upload(alice, trial["id"], "cam0", b"data", filename="a.npz", kind="audio")
    assert wrong.status_code == 422 and wrong.json()["detail"]["field"] == "kind"
    empty = api.upload(alice, trial["id"], "cam0", b"", filename="a.npz")
    assert empty.status_code == 422 and empty.json()["detail"]["field"] == "file"
    assert len(stored_files(store.root)) == 2


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return buffer.getvalue()


def test_unreadable_keypoints_are_refused_with_the_reason(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    trial = _trial(api, alice)
    cases = {
        "k.json": (b'{"people": []}', "NPZ (keypoints, layout, fps) or a zip"),
        "k.npz": (b"PK\x03\x04 cut short", "neither"),
        "bad.zip": (_zip({"f/1.json": b'{"people": [{"keypoints": [1, 2, 3]}]}'}), "people"),
    }
    for name, (content, message) in cases.items():
        response = api.upload(alice, trial["id"], "cam0", content, filename=name)
        assert response.status_code == 422, response.text
        detail = response.json()["detail"]
        assert detail["field"] == "file" and message in detail["message"], detail
        assert str(store.root) not in detail["message"]  # no server path leaks
    escape = _zip({"../../escape.json": b'{"people": []}'})
    response = api.upload(alice, trial["id"], "cam0", escape, filename="x.zip")
    assert response.status_code == 422 and "outside its folder" in response.text
    assert stored_files(store.root) == [] and _uploads(database_url, trial["id"]) == []


def test_kind_sent_after_the_file_is_honoured(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    trial = _trial(api, alice)
    boundary = "xyzBOUNDARY"
    body = (
        (
            f"--{boundary}\r\n"
            'Content-Disposition: form-data; name="file"; filename="keys.mp4"\r\n'
            "Content-Type: application/octet-stream\r\n\r\n"
        ).encode()
        + keypoints_npz_bytes()
        + (
            f"\r\n--{boundary}\r\n"
            'Content-Disposition: form-data; name="kind"\r\n\r\n'
            "keypoints\r\n"
            f"--{boundary}--\r\n"
        ).encode()
    )
    response = api.client.put(
        f"{API}/trials/{trial['id']}/uploads/cam0",
        content=body,
        headers={**alice.headers, "Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    assert response.status_code == 201, response.text
    assert response.json()["kind"] == "keypoints"
    (row,) = _uploads(database_url, trial["id"])
    assert row.storage_key.endswith(".npz") and store.exists(row.storage_key)
    assert len(stored_files(store.root)) == 1


def test_malformed_requests(api: Api, alice: Account, store: LocalArtifactStore) -> None:
    trial = _trial(api, alice)
    url = f"{API}/trials/{trial['id']}/uploads/cam0"
    not_form = api.client.put(
        url, content=b"raw", headers={**alice.headers, "Content-Type": "video/mp4"}
    )
    assert not_form.status_code == 415 and not_form.json()["detail"]["field"] == "content-type"
    no_file = api.client.put(
        url, data={"kind": "video"}, files={"other": ("a", b"x")}, headers=alice.headers
    )
    assert no_file.status_code == 422 and no_file.json()["detail"]["field"] == "file"
    truncated = api.client.put(
        url,
        content=b'--b\r\nContent-Disposition: form-data; name="file"; filename="a.npz"\r\n\r\nabc',
        headers={**alice.headers, "Content-Type": "multipart/form-data; boundary=b"},
    )
    assert truncated.status_code == 422 and truncated.json()["detail"]["field"] == "file"
    assert stored_files(store.root) == []


def test_uploads_are_refused_while_the_trial_is_queued(
    api: Api, alice: Account, database_url: str, tmp_path: Path
) -> None:
    session = api.session(alice)
    trial_id = api.uploaded_trial(alice, session["id"])
    api.ok(api.client.post(f"{API}/trials/{trial_id}/process", headers=alice.headers), 202)
    response = api.upload(alice, trial_id, "cam0", video_bytes(tmp_path))
    assert response.status_code == 409 and response.json()["detail"]["field"] == "status"
    with session_scope(database_url) as db:
        assert db.get_one(Trial, trial_id).status.value == "queued"


def test_keypoint_files_are_checked_against_what_they_claim(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str
) -> None:
    """Issue 27: a 6.7 kB NPZ claiming (1e9, 25, 3) was stored with frame_count 1e9 and
    killed the worker; 300,000 frames had no cap; all-NaN and 1e300 keypoints were accepted
    and failed in sync. Each is refused naming the file and the fix, and nothing is kept."""
    trial = _trial(api, alice)
    npzs = hostile_npzs()
    expected = {
        "header claims 1e9 frames": "declares float64 (1000000000, 25, 3)",
        "300,000 frames": "larger than",  # over this test server's 64 kB upload limit
        "100,001 frames": "100,001 frames, over the limit of 100,000",
        "all NaN": "no keypoint is present in any of its 30 frames",
        "1e300 coordinates": "coordinates reach 1e+300 px",
    }
    for name, words in expected.items():
        content, code = npzs[name]
        response = api.upload(alice, trial["id"], "cam0", content, filename="walk_cam0.npz")
        assert response.status_code == code, (name, response.text)
        detail = response.json()["detail"]
        assert detail["field"] == "file" and words in detail["message"], (name, detail)
        if name != "300,000 frames":
            assert detail["message"].startswith("walk_cam0.npz: ")
    assert stored_files(store.root) == [] and _uploads(database_url, trial["id"]) == []
    good = keypoints_npz_bytes(frames=7)
    fine = api.ok(api.upload(alice, trial["id"], "cam0", good, filename="k.npz"), 201)
    assert fine["frame_count"] == 7


def test_two_cameras_at_one_place_are_refused_with_the_calibration(
    api: Api, alice: Account
) -> None:
    doc = calibration_doc(("left", "right", "side"))
    doc["cameras"][2].update(R=doc["cameras"][1]["R"], t=doc["cameras"][1]["t"])
    subject = api.subject(alice)
    response = api.client.post(
        f"{API}/sessions",
        json={"subject_id": subject["id"], "calibration": doc},
        headers=alice.headers,
    )
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert detail["field"] == "calibration"
    assert "cameras right and side are at the same place (0.0 mm apart" in detail["message"]
    doc["cameras"][2]["t"] = [0.3, 0.0, 3.0]
    api.ok(
        api.client.post(
            f"{API}/sessions",
            json={"subject_id": subject["id"], "calibration": doc},
            headers=alice.headers,
        ),
        201,
    )
