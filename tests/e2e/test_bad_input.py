"""Bad input over real HTTP: each answered with a clear 4xx (field and message), never 5xx."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services.client import ApiResponseError, Client
from tests.e2e.conftest import MAX_UPLOAD_BYTES, E2EStack

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _fails(call, status: int | tuple[int, ...]) -> ApiResponseError:  # noqa: ANN001
    with pytest.raises(ApiResponseError) as info:
        call()
    err = info.value
    expected = (status,) if isinstance(status, int) else status
    assert err.status_code in expected, err
    assert err.message, err
    return err


@pytest.fixture(scope="module")
def owned(pg_stack: E2EStack, video_session: Path) -> tuple[str, dict[str, int]]:
    """A user's token and the ids of its subject, session and trial (with a cam0 video)."""
    _, token = pg_stack.user()
    calibration = json.loads((video_session / "calibration.json").read_text())
    with pg_stack.client(token) as api:
        subject = api.create_subject("bad-input", 1.75, 70.0)
        session = api.create_session(subject["id"], calibration)
        trial = api.create_trial(session["id"], "walk", "dynamic")
        api.upload(trial["id"], "cam0", video_session / "videos" / "squat" / "cam0.mp4")
    return token, {"subject": subject["id"], "session": session["id"], "trial": trial["id"]}


def test_corrupt_video_is_422(pg_stack: E2EStack, owned, tmp_path: Path) -> None:  # noqa: ANN001
    token, ids = owned
    bad = tmp_path / "corrupt.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"not really a video" * 500)
    with pg_stack.client(token) as api:
        err = _fails(lambda: api.upload(ids["trial"], "cam1", bad), (415, 422))
    assert err.field == "file"


def test_unknown_camera_is_422(pg_stack: E2EStack, owned, video_session: Path) -> None:  # noqa: ANN001
    token, ids = owned
    video = video_session / "videos" / "squat" / "cam1.mp4"
    with pg_stack.client(token) as api:
        err = _fails(lambda: api.upload(ids["trial"], "cam7", video), 422)
        assert err.field == "camera" and "cam0" in err.message
        _fails(lambda: api.upload(ids["trial"], "..%2F..%2Fetc", video), (404, 422))


def test_oversize_upload_is_413(pg_stack: E2EStack, owned, tmp_path: Path) -> None:  # noqa: ANN001
    token, ids = owned
    big = tmp_path / "big.mp4"
    with open(big, "wb") as f:
        f.truncate(MAX_UPLOAD_BYTES + 1024 * 1024)
    with pg_stack.client(token) as api:
        err = _fails(lambda: api.upload(ids["trial"], "cam1", big), 413)
        assert err.field == "file"
        assert {u["camera"] for u in api.request("GET", f"/trials/{ids['trial']}/uploads").json()[
            "data"
        ]} == {"cam0"}  # fmt: skip


def test_path_traversal_filename_is_only_a_display_name(
    pg_stack: E2EStack,
    owned,  # noqa: ANN001
    video_session: Path,
) -> None:
    token, ids = owned
    video = video_session / "videos" / "squat" / "cam1.mp4"
    with pg_stack.client(token) as api:
        up = api.upload(ids["trial"], "cam1", video, filename="../../../../etc/passwd.mp4")
    assert up["filename"] == "passwd.mp4"
    assert not (Path("/etc") / "passwd.mp4").exists()
    stored = list(pg_stack.settings.artifacts_dir.rglob("*"))
    assert all(pg_stack.settings.artifacts_dir in p.resolve().parents for p in stored)
    with Client(pg_stack.base_url, token) as api:
        _fails(lambda: api.upload(ids["trial"], "cam1", video, kind="../video"), 422)


def test_another_users_ids_are_404(pg_stack: E2EStack, owned, video_session: Path) -> None:  # noqa: ANN001
    _, ids = owned
    _, intruder = pg_stack.user()
    video = video_session / "videos" / "squat" / "cam1.mp4"
    with pg_stack.client(intruder) as api:
        _fails(lambda: api.request("GET", f"/subjects/{ids['subject']}"), 404)
        _fails(lambda: api.request("GET", f"/sessions/{ids['session']}"), 404)
        _fails(lambda: api.trial(ids["trial"]), 404)
        _fails(lambda: api.upload(ids["trial"], "cam1", video), 404)
        _fails(lambda: api.process_trial(ids["trial"]), 404)
        _fails(lambda: api.process_session(ids["session"]), 404)
        _fails(lambda: api.download_session(ids["session"], Path("/nonexistent/x.zip")), 404)
        _fails(lambda: api.create_session(ids["subject"], None), (404, 422))
        _fails(lambda: api.create_trial(ids["session"], "x", "dynamic"), (404, 422))
        _fails(lambda: api.create_batch({"session_ids": [ids["session"]]}), 404)
        _fails(lambda: api.create_batch({"session_ids": [1]}, all_users=True), 403)
    with pg_stack.client("mf_not-a-real-token") as api:
        _fails(lambda: api.trial(ids["trial"]), 401)
