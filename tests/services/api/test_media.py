"""The video panel's API: videos streamed with Range support (signed URLs for <video>), the
copy of videos browsers cannot decode, and a run's 2D keypoints as JSON."""

from __future__ import annotations

import hashlib
import hmac
import json
import tempfile
import time
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import cv2
import numpy as np
import pytest

from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import BODY_25, to_markerflow
from pipeline.pose.result import PoseResult
from pipeline.pose.stub import BODY25_INDEX
from services.api import playable_video
from services.api.playable_video import fourcc
from services.api.routes.media import VIDEO_URL_TTL_S
from services.db import artifacts
from services.db.engine import session_scope
from services.db.enums import ArtifactKind, StepName
from services.db.tables import Trial
from services.settings import DEFAULT_SECRET, Settings
from services.storage import LocalArtifactStore, artifact_key
from tests.report_docs import make_report, triangulation
from tests.services.api.factory import API, Account, Api, video_bytes

#: The real recording `markerflow models fetch` unpacks: cam01 is H.264, cam02 VP9.
DEMO_VIDEOS = Path(__file__).resolve().parents[3] / "models/assets/pose2sim-demo-single/0.10.49"


@pytest.fixture
def settings(settings: Settings) -> Settings:
    # The demo videos are up to 1.8 MB; conftest's 64 KiB limit is for the upload tests.
    return settings.model_copy(update={"max_upload_bytes": 8 * 1024 * 1024})


def _trial_with_videos(api: Api, who: Account, videos: dict[str, bytes]) -> int:
    session = api.session(who)
    trial_id = api.trial(who, session["id"])["id"]
    for camera, content in videos.items():
        api.ok(api.upload(who, trial_id, camera, content, filename=f"{camera}.mp4"), 201)
    return trial_id


def _signed_urls(api: Api, who: Account, trial_id: int) -> dict[str, str]:
    page = api.ok(api.client.get(f"{API}/trials/{trial_id}/videos", headers=who.headers))
    assert page["count"] == len(page["data"])
    return {v["camera"]: v["url"] for v in page["data"]}


def _decoded(content: bytes, suffix: str) -> tuple[int, tuple[int, int], float]:
    """(frames, (width, height), fps) of a video file's bytes, decoded with OpenCV."""
    with tempfile.NamedTemporaryFile(suffix=suffix) as fh:
        fh.write(content)
        fh.flush()
        capture = cv2.VideoCapture(fh.name)
        frames = 0
        size = (
            int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
        fps = capture.get(cv2.CAP_PROP_FPS)
        while capture.read()[0]:
            frames += 1
        capture.release()
    return frames, size, round(fps, 3)


@pytest.mark.slow
@pytest.mark.skipif(not DEMO_VIDEOS.is_dir(), reason="run `markerflow models fetch` first")
def test_real_videos_stream_as_uploaded_with_ranges(api: Api, alice: Account) -> None:
    files = {
        "cam0": (DEMO_VIDEOS / "videos/cam01.mp4").read_bytes(),
        "cam1": (DEMO_VIDEOS / "videos/cam02.mp4").read_bytes(),
    }
    trial_id = _trial_with_videos(api, alice, files)
    urls = _signed_urls(api, alice, trial_id)
    assert list(urls) == ["cam0", "cam1"]
    for camera, content in files.items():
        whole = api.client.get(urls[camera])  # no bearer token: the signature is enough
        assert whole.status_code == 200, whole.text
        assert whole.headers["content-type"] == "video/mp4"
        assert whole.headers["accept-ranges"] == "bytes"
        assert whole.content == content  # H.264 and VP9 are served untouched

        part = api.client.get(urls[camera], headers={"Range": "bytes=1000-1999"})
        assert part.status_code == 206
        assert part.headers["content-range"] == f"bytes 1000-1999/{len(content)}"
        assert part.content == content[1000:2000]

        tail = api.client.get(urls[camera], headers={"Range": f"bytes={len(content) - 10}-"})
        assert tail.status_code == 206 and tail.content == content[-10:]

        beyond = api.client.get(urls[camera], headers={"Range": f"bytes={len(content) + 5}-"})
        assert beyond.status_code == 416


@pytest.mark.parametrize(
    ("encoder", "media_type", "suffix", "codec"),
    [
        ("ffmpeg", "video/mp4", ".browser.mp4", "h264"),
        ("opencv", "video/webm", ".browser.webm", "vp80"),
    ],
)
def test_mp4v_is_served_as_a_copy_with_the_same_frames(
    api: Api,
    alice: Account,
    store: LocalArtifactStore,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    encoder: str,
    media_type: str,
    suffix: str,
    codec: str,
) -> None:
    if encoder == "opencv":  # the fallback where imageio-ffmpeg's binary is missing
        monkeypatch.setattr(playable_video, "_ffmpeg", lambda: None)
    content = video_bytes(tmp_path, frames=12, fps=10.0)
    trial_id = _trial_with_videos(api, alice, {"cam0": content, "cam1": content})
    # With the bearer token instead of a signature:
    response = api.client.get(f"{API}/trials/{trial_id}/videos/cam0", headers=alice.headers)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == media_type
    assert "inline" in response.headers["content-disposition"]
    assert _decoded(response.content, suffix) == (12, (64, 48), 10.0)
    copy = store.path_for(next(k for k in _keys(store) if k.endswith(suffix)))
    assert fourcc(copy) == codec
    # Frame i is stamped i / fps, so the overlay's frame maps onto it.
    capture = cv2.VideoCapture(str(copy))
    stamps = []
    while capture.grab():
        stamps.append(capture.get(cv2.CAP_PROP_POS_MSEC))
    capture.release()
    np.testing.assert_allclose(np.diff(stamps), 100.0, atol=1.0)

    again = api.client.get(
        f"{API}/trials/{trial_id}/videos/cam0", headers={**alice.headers, "Range": "bytes=4-99"}
    )
    assert again.status_code == 206 and again.content == response.content[4:100]

    # Re-uploading the camera drops the old file and its copy.
    api.ok(api.upload(alice, trial_id, "cam0", video_bytes(tmp_path, frames=5)), 200)
    assert not any(k.endswith(suffix) for k in _keys(store))


def _keys(store: LocalArtifactStore) -> list[str]:
    return [str(p.relative_to(store.root)) for p in store.root.rglob("*") if p.is_file()]


def _forged(path: str, trial_id: int, camera: str, key: bytes, viewer: int) -> str:
    """A link signed as an attacker who guessed `key` would sign it, old or new format."""
    expires = int(time.time()) + 600
    message = f"video:{trial_id}:{camera}:{viewer}:{expires}".encode()
    signature = hmac.new(key, message, hashlib.sha256).hexdigest()
    return f"{path}?viewer={viewer}&expires={expires}&signature={signature}"


def test_video_routes_check_ownership_and_signatures(
    api: Api, alice: Account, bob: Account, tmp_path: Path
) -> None:
    trial_id = _trial_with_videos(api, alice, {"cam0": video_bytes(tmp_path)})
    url = _signed_urls(api, alice, trial_id)["cam0"]
    query = parse_qs(urlsplit(url).query)
    path = urlsplit(url).path
    assert path == f"{API}/trials/{trial_id}/videos/cam0"
    # Links expire within minutes, not hours.
    assert (
        time.time() + 60
        < int(query["expires"][0])
        <= time.time() + VIDEO_URL_TTL_S
        <= (time.time() + 1800)
    )

    assert api.client.get(url).status_code == 200
    # Another user's trial is not found, listed or streamed with their own token.
    for route in (f"{API}/trials/{trial_id}/videos", path):
        assert api.client.get(route, headers=bob.headers).status_code == 404
    assert api.client.get(path).status_code == 401
    viewer, expires, signature = (query[k][0] for k in ("viewer", "expires", "signature"))
    bob_viewer = api.ok(api.client.get(f"{API}/auth/tokens", headers=bob.headers))["data"][0]["id"]
    # A signature for one camera, trial, viewer or expiry does not open another.
    forged = [
        f"{path}?viewer={viewer}&expires={int(expires) + 1}&signature={signature}",
        f"{API}/trials/{trial_id}/videos/cam1?{urlsplit(url).query}",
        f"{path}?viewer={viewer}&expires={int(time.time()) - 1}&signature={signature}",
        f"{path}?viewer={viewer}&expires={expires}&signature={'0' * 64}",
        f"{path}?viewer={bob_viewer}&expires={expires}&signature={signature}",
        f"{path}?expires={expires}&signature={signature}",  # the old, unbound format
        # Signed with the old public default, or any other guessable key.
        *(
            _forged(path, trial_id, "cam0", key, int(viewer))
            for key in (DEFAULT_SECRET.encode(), b"", b"secret", b"test-secret-not-default!")
        ),
    ]
    for bad in forged:
        response = api.client.get(bad)
        assert response.status_code == 403, (bad, response.text)
        assert response.json()["detail"]["field"] == "signature"
    # A signature that is not lowercase hex (e.g. non-ASCII) is refused, never a 500; NUL is
    # the input policy's 422.
    for odd, status in (("%C3%A9", 403), ("A" * 64, 403), ("0" * 65, 403), ("%00" * 64, 422)):
        response = api.client.get(f"{path}?viewer={viewer}&expires={expires}&signature={odd}")
        assert response.status_code == status, (odd, response.text)
    # The spec says either way in: a bearer token or a signed link.
    spec = api.client.get(f"{API}/openapi.json").json()
    security = spec["paths"][f"{API}/trials/{{trial_id}}/videos/{{camera}}"]["get"]["security"]
    assert {next(iter(s)) for s in security} == {"HTTPBearer", "APIKeyQuery"}
    # A camera without a video answers 404 naming it.
    missing = api.client.get(f"{API}/trials/{trial_id}/videos/cam1", headers=alice.headers)
    assert missing.status_code == 404 and "cam1" in missing.json()["detail"]["message"]


def test_a_revoked_token_closes_its_video_links(api: Api, alice: Account, tmp_path: Path) -> None:
    trial_id = _trial_with_videos(api, alice, {"cam0": video_bytes(tmp_path)})
    issued = api.ok(
        api.client.post(f"{API}/auth/tokens", json={"name": "viewer"}, headers=alice.headers),
        201,
    )
    second = {"Authorization": f"Bearer {issued['token']}"}
    page = api.ok(api.client.get(f"{API}/trials/{trial_id}/videos", headers=second))
    url = page["data"][0]["url"]
    mine = _signed_urls(api, alice, trial_id)["cam0"]
    assert api.client.get(url).status_code == 200
    api.ok(api.client.delete(f"{API}/auth/tokens/{issued['id']}", headers=alice.headers), 204)
    assert api.client.get(url).status_code == 403
    # The links alice's other token asked for are not touched.
    assert api.client.get(mine).status_code == 200


def _seed_keypoints(
    api: Api, who: Account, database_url: str, store: LocalArtifactStore, *, report: Any = None
) -> tuple[int, dict[str, np.ndarray]]:
    """A processed run's pose artifacts (BODY_25 NPZ per camera, as the stub writes them)
    and, if `report`, that document as its report.json."""
    session = api.session(who)
    trial_id = api.uploaded_trial(who, session["id"])
    run_id = api.ok(api.client.post(f"{API}/trials/{trial_id}/process", headers=who.headers), 202)[
        "id"
    ]
    rng = np.random.default_rng(0)
    truth = {}
    with session_scope(database_url) as db:
        trial = db.get_one(Trial, trial_id)
        for index, (camera, frames) in enumerate((("cam0", 7), ("cam1", 9))):
            ours = np.concatenate(
                [rng.uniform(0, 64, (frames, 20, 2)), rng.uniform(0.3, 1, (frames, 20, 1))], -1
            )
            ours[2, 5] = (np.nan, np.nan, 0.0)  # a keypoint not found
            body25 = np.full((frames, 25, 3), np.nan)
            body25[:, BODY25_INDEX] = ours
            path = store.root / f"{camera}.npz"
            write_keypoints_npz(path, PoseResult(body25, BODY_25, "stub", 30.0))
            key = artifact_key(
                trial.session_id, trial.id, run_id, ArtifactKind.KEYPOINTS_2D, camera_index=index
            )
            stored = store.put_file(key, path)
            artifacts.upsert_artifact(
                db,
                run_id=run_id,
                step=StepName.POSE,
                kind=ArtifactKind.KEYPOINTS_2D,
                storage_key=key,
                size_bytes=stored.size,
                sha256=stored.sha256,
            )
            # midHip is derived (the hips' midpoint), as for every layout.
            truth[camera] = to_markerflow(body25, BODY_25)
            assert np.array_equal(truth[camera][:, :7], ours[:, :7], equal_nan=True)
        if report is not None:
            key = artifact_key(trial.session_id, trial.id, run_id, ArtifactKind.REPORT_JSON)
            stored = store.put_stream(key, [json.dumps(report).encode()])
            artifacts.upsert_artifact(
                db,
                run_id=run_id,
                step=StepName.IK,
                kind=ArtifactKind.REPORT_JSON,
                storage_key=key,
                size_bytes=stored.size,
                sha256=stored.sha256,
            )
    return run_id, truth


def test_run_keypoints_2d_json(
    api: Api, alice: Account, bob: Account, database_url: str, store: LocalArtifactStore
) -> None:
    trim = {"triangulation": triangulation(first_frame={"cam0": 0, "cam1": 2})}
    report = make_report(trim).model_dump(mode="json")
    run_id, truth = _seed_keypoints(api, alice, database_url, store, report=report)
    body = api.ok(api.client.get(f"{API}/runs/{run_id}/keypoints-2d", headers=alice.headers))
    assert body["run_id"] == run_id and body["keypoint_names"] == list(KEYPOINTS)
    assert [c["camera"] for c in body["cameras"]] == ["cam0", "cam1"]
    for cam in body["cameras"]:
        expected = truth[cam["camera"]]
        assert cam["fps"] == 30.0 and cam["frames"] == len(expected)
        kp = cam["keypoints"]
        assert (len(kp), len(kp[0]), len(kp[0][0])) == expected.shape
        assert kp[2][5] == [None, None, 0.0]  # NaN -> null, valid JSON
        got = np.array([[p if p[0] is not None else [np.nan, np.nan, 0.0] for p in f] for f in kp])
        np.testing.assert_allclose(got, expected, atol=0.006, equal_nan=True)
    assert {c["camera"]: c["first_frame"] for c in body["cameras"]} == {"cam0": 0, "cam1": 2}

    one = api.ok(
        api.client.get(f"{API}/runs/{run_id}/keypoints-2d?camera=cam1", headers=alice.headers)
    )
    assert [c["camera"] for c in one["cameras"]] == ["cam1"]
    none = api.client.get(f"{API}/runs/{run_id}/keypoints-2d?camera=cam9", headers=alice.headers)
    assert none.status_code == 404
    assert (
        api.client.get(f"{API}/runs/{run_id}/keypoints-2d", headers=bob.headers).status_code == 404
    )


def test_run_keypoints_2d_before_the_report(
    api: Api, alice: Account, database_url: str, store: LocalArtifactStore
) -> None:
    run_id, _ = _seed_keypoints(api, alice, database_url, store)
    body = api.ok(api.client.get(f"{API}/runs/{run_id}/keypoints-2d", headers=alice.headers))
    assert [c["first_frame"] for c in body["cameras"]] == [None, None]


def test_run_keypoints_2d_with_a_report_off_the_schema(
    api: Api,
    alice: Account,
    database_url: str,
    store: LocalArtifactStore,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A report that fails the schema (here, its first frames are not frame numbers) gives no
    sync trim, said in the log; the keypoints, which do not depend on it, are still served."""
    trim = {"triangulation": triangulation(first_frame={"cam0": 0, "cam1": 2})}
    report = make_report(trim).model_dump(mode="json")
    report["steps"]["triangulation"]["first_frame"]["cam1"] = "two"
    run_id, _ = _seed_keypoints(api, alice, database_url, store, report=report)
    body = api.ok(api.client.get(f"{API}/runs/{run_id}/keypoints-2d", headers=alice.headers))
    assert [c["first_frame"] for c in body["cameras"]] == [None, None]
    assert "steps.triangulation.first_frame.cam1" in caplog.text


def test_media_routes_are_typed_in_openapi(api: Api) -> None:
    doc = api.ok(api.client.get(f"{API}/openapi.json"))
    videos = doc["paths"][f"{API}/trials/{{trial_id}}/videos"]["get"]["responses"]["200"]
    assert "Page_TrialVideo_" in json.dumps(videos)
    stream = doc["paths"][f"{API}/trials/{{trial_id}}/videos/{{camera}}"]["get"]["responses"]
    assert {"200", "206", "416"} <= set(stream) and "video/webm" in stream["200"]["content"]
    kp = doc["paths"][f"{API}/runs/{{run_id}}/keypoints-2d"]["get"]["responses"]["200"]
    assert "RunKeypoints2D" in json.dumps(kp)
    assert "first_frame" in doc["components"]["schemas"]["CameraKeypoints2D"]["properties"]
