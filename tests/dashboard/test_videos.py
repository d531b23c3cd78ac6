"""The trial page's videos in Chromium against the real stack: a synthetic two-camera session
(stub disk videos, OpenCV's mp4v, so the API serves its WebM copies) is processed, and on
its trial page each camera's video plays, the overlay's keypoint rings sit on the disks the
video shows at the clock's frame, and scrubbing or playing moves the videos with the clock."""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from models.registry import assets_root
from pipeline.camera import Camera, cameras_to_dict
from pipeline.markers import KEYPOINTS
from pipeline.pose.stub import StubDetector
from pipeline.synthetic.sessions import SyntheticSession
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    UI_TIMEOUT_MS,
    run_failures,
    script_errors,
    scrub_to,
    sign_in,
    upload_session_via_api,
    wait_run_status,
)

pytestmark = pytest.mark.browser

REPO_ROOT = Path(__file__).resolve().parents[2]
#: Where the keypoints the API serves may lie from the disks the browser shows (px): the
#: same detector, on the upload's frames there and the WebM copy's here.
DISK_TOLERANCE_PX = 1.5
RING_RADIUS_CSS_PX = 4.5  # videos.js draws each keypoint as a ring of this radius
#: The first request of a video makes its browser copy (x264, a second or two per camera
#: here, longer on a loaded machine).
FIRST_LOAD_MS = 120_000

CAMERAS_READY = """() => {
  const videos = [...document.querySelectorAll('#videos video')];
  return videos.length === 2 && videos.every((v) => v.readyState >= 2 && !v.seeking && !v.error);
}"""

VIDEO_FRAME_PNG = """(camera) => {
  const video = document.querySelector(`.video-tile[data-camera='${camera}'] video`);
  const canvas = document.createElement('canvas');
  canvas.width = video.videoWidth;
  canvas.height = video.videoHeight;
  canvas.getContext('2d').drawImage(video, 0, 0);
  return canvas.toDataURL('image/png');
}"""

TILE_STATE = """(camera) => {
  const tile = document.querySelector(`.video-tile[data-camera='${camera}']`);
  const video = tile.querySelector('video');
  const overlay = tile.querySelector('canvas.video-overlay');
  const shown = video.getBoundingClientRect(); // after the zoom's transform
  const box = overlay.getBoundingClientRect();
  return {
    currentTime: video.currentTime, paused: video.paused, readyState: video.readyState,
    videoWidth: video.videoWidth, videoHeight: video.videoHeight,
    videoLeft: shown.left - box.left, videoTop: shown.top - box.top,
    videoRectWidth: shown.width, videoRectHeight: shown.height,
    boxWidth: overlay.clientWidth, boxHeight: overlay.clientHeight,
    canvasWidth: overlay.width, frame: Number(overlay.dataset.frame),
    drawn: Number(overlay.dataset.drawn), overlay: overlay.toDataURL('image/png'),
  };
}"""


def _png(data_url: str, flags: int) -> np.ndarray:
    raw = base64.b64decode(data_url.split(",", 1)[1])
    image = cv2.imdecode(np.frombuffer(raw, np.uint8), flags)
    assert image is not None, "not a PNG"
    return image


def _disks(page: Any, camera: str) -> np.ndarray:
    """The stub detector's (20, 3) keypoints on the frame the browser shows for `camera`."""
    frame = _png(page.evaluate(VIDEO_FRAME_PNG, camera), cv2.IMREAD_COLOR)
    return StubDetector().estimate([frame]).to_markerflow()[0]


def _ring_hits(state: dict[str, Any], u: float, v: float) -> float:
    """Share of 24 points on the ring around video pixel (u, v) the overlay painted."""
    alpha = _png(state["overlay"], cv2.IMREAD_UNCHANGED)[..., 3]
    # Where the browser put the picture: object-fit: contain within the <video>'s own
    # (transformed) rectangle, measured in the page, not taken from videos.js's arithmetic.
    rw, rh = state["videoRectWidth"], state["videoRectHeight"]
    scale = min(rw / state["videoWidth"], rh / state["videoHeight"])
    dx = state["videoLeft"] + (rw - state["videoWidth"] * scale) / 2
    dy = state["videoTop"] + (rh - state["videoHeight"] * scale) / 2
    dpr = state["canvasWidth"] / state["boxWidth"]
    x, y = (dx + u * scale) * dpr, (dy + v * scale) * dpr
    hits = 0
    for k in range(24):
        a = 2 * math.pi * k / 24
        px = round(x + RING_RADIUS_CSS_PX * dpr * math.cos(a))
        py = round(y + RING_RADIUS_CSS_PX * dpr * math.sin(a))
        inside = 0 <= py < alpha.shape[0] and 0 <= px < alpha.shape[1]
        hits += bool(inside and alpha[py, px] > 0)
    return hits / 24


def _check_overlay_on_disks(page: Any, camera: str, keypoints: list[Any], frame: int) -> int:
    """The API's keypoints of `frame` are where the shown frame's disks are, and the overlay
    drew a ring around each; returns how many keypoints were checked."""
    state = page.evaluate(TILE_STATE, camera)
    assert state["frame"] == frame, (camera, state["frame"], frame)
    disks = _disks(page, camera)
    served = keypoints[frame]
    checked = 0
    for k, name in enumerate(KEYPOINTS):
        u, v, conf = served[k]
        if u is None or conf < 0.5 or not disks[k, 2] > 0.5:
            continue
        off = math.hypot(disks[k, 0] - u, disks[k, 1] - v)
        assert off < DISK_TOLERANCE_PX, f"{camera} frame {frame} {name}: {off:.2f} px off"
        assert _ring_hits(state, u, v) >= 0.75, f"{camera} frame {frame} {name}: no ring drawn"
        checked += 1
    assert checked >= 12, f"{camera} frame {frame}: only {checked} keypoints both seen and served"
    assert state["drawn"] >= checked
    return checked


def _scrub_to(page: Any, frame: int) -> None:
    scrub_to(page, frame)
    page.wait_for_function(CAMERAS_READY, timeout=UI_TIMEOUT_MS)


def _save(png: bytes, name: str, artifacts_dir: Path) -> None:
    (artifacts_dir / name).write_bytes(png)


def test_trial_videos_overlay_and_sync(
    page: Any, stack: Stack, synthetic_session: SyntheticSession, artifacts_dir: Path
) -> None:
    ids = upload_session_via_api(stack, synthetic_session)
    with stack.api() as api:
        session_id = api.get(f"/trials/{ids['squat']}").json()["session_id"]
        queued = api.post(f"/sessions/{session_id}/process").json()["data"]
    run_id = next(r["id"] for r in queued if r["trial_id"] == ids["squat"])
    run = wait_run_status(stack, run_id, {"done", "failed"})
    assert run["status"] == "done", run_failures(stack, session_id)
    with stack.api() as api:
        served = api.get(f"/runs/{run_id}/keypoints-2d").json()
    cams = {c["camera"]: c for c in served["cameras"]}
    assert set(cams) == {"cam0", "cam1"}
    first = {name: c["first_frame"] for name, c in cams.items()}
    # The synthetic cameras start at different times, so the trims differ.
    assert None not in first.values() and len(set(first.values())) == 2, first

    sign_in(page, stack)
    page.goto(f"/trials/{ids['squat']}")
    page.wait_for_selector("#videos .video-tile", timeout=UI_TIMEOUT_MS)
    page.wait_for_function(CAMERAS_READY, timeout=FIRST_LOAD_MS)

    # 1) at the first 3D frame each video shows its own first_frame, under its keypoints
    for camera in cams:
        _check_overlay_on_disks(page, camera, cams[camera]["keypoints"], first[camera])

    # 2) scrubbing seeks every video to the clock's frame, mid-interval
    n_frames = int(page.locator("#scrub").get_attribute("max")) + 1
    target = n_frames // 2
    _scrub_to(page, target)
    for camera, cam in cams.items():
        state = page.evaluate(TILE_STATE, camera)
        expected_s = (first[camera] + target + 0.5) / cam["fps"]
        assert abs(state["currentTime"] - expected_s) < 1e-3, (camera, state["currentTime"])
        _check_overlay_on_disks(page, camera, cam["keypoints"], first[camera] + target)

    # 3) playing: the videos play (and go on when the clock loops), the clock follows them,
    # and pausing lines them up again
    _scrub_to(page, 0)
    page.click("#play")
    page.wait_for_function(
        "() => [...document.querySelectorAll('#videos video')].every((v) => !v.paused)",
        timeout=UI_TIMEOUT_MS,
    )
    page.wait_for_function(
        "() => Number(document.querySelector('#scrub').value) > 20", timeout=UI_TIMEOUT_MS
    )
    page.click("#play")
    page.wait_for_function(CAMERAS_READY, timeout=UI_TIMEOUT_MS)
    clock_frame = int(page.locator("#scrub").input_value())  # wherever it stopped (it loops)
    for camera, cam in cams.items():
        state = page.evaluate(TILE_STATE, camera)
        assert state["paused"]
        assert state["frame"] == first[camera] + clock_frame
        expected_s = (first[camera] + clock_frame + 0.5) / cam["fps"]
        assert abs(state["currentTime"] - expected_s) < 1e-3

    # 4) back to a frame for the screenshots, overlay checked once more
    _scrub_to(page, target)
    _check_overlay_on_disks(page, "cam0", cams["cam0"]["keypoints"], first["cam0"] + target)
    page.locator("#videos-card").scroll_into_view_if_needed()
    page.evaluate("document.querySelector('#videos-card').scrollIntoView({block: 'center'})")
    page.wait_for_timeout(200)
    _save(page.screenshot(), "videos-trial-page.png", artifacts_dir)
    _save(page.locator("#videos-card").screenshot(), "videos-card.png", artifacts_dir)

    # 5) one camera at a time, and the overlay can be turned off
    page.select_option("#video-camera", "cam1")
    assert page.locator(".video-tile[data-camera='cam0']").is_hidden()
    page.wait_for_timeout(200)
    _save(page.locator("#videos-card").screenshot(), "videos-cam1.png", artifacts_dir)
    # unzoomed, the whole frame shows and the rings still sit on the disks
    page.uncheck("#video-zoom-toggle")
    _check_overlay_on_disks(page, "cam1", cams["cam1"]["keypoints"], first["cam1"] + target)
    page.uncheck("#video-overlay-toggle")
    assert page.evaluate(TILE_STATE, "cam1")["drawn"] == 0
    assert script_errors(page) == []


DEMO_VIDEOS = assets_root() / "pose2sim-demo-single" / "0.10.49" / "videos"


@pytest.mark.skipif(not DEMO_VIDEOS.is_dir(), reason="run `markerflow models fetch` first")
def test_real_videos_show_the_clocks_frame(page: Any, stack: Stack, artifacts_dir: Path) -> None:
    """The Pose2Sim demo's real videos (1080x1920, H.264 and VP9, served as uploaded) on a
    trial not processed yet: they load, and after scrubbing each shows exactly the frame
    OpenCV decodes at that index."""
    names = ("cam01", "cam02")
    K = np.array([[1500.0, 0, 540], [0, 1500.0, 960], [0, 0, 1]])
    cameras = [
        Camera(n, K, np.zeros(5), (1080, 1920), np.eye(3), np.array([0.5 * i, 0, 3.0]))
        for i, n in enumerate(names)
    ]
    with stack.api() as api:
        body = {"name": "demo", "height_m": 1.7, "mass_kg": 70.0}
        subject_id = api.post("/subjects", json=body).json()["id"]
        body = {"subject_id": subject_id, "calibration": cameras_to_dict(cameras)}
        session_id = api.post("/sessions", json=body).json()["id"]
        body = {"session_id": session_id, "name": "Demo_SinglePerson", "kind": "dynamic"}
        trial_id = api.post("/trials", json=body).json()["id"]
        for name in names:
            with (DEMO_VIDEOS / f"{name}.mp4").open("rb") as fh:
                files = {"file": (f"{name}.mp4", fh, "video/mp4")}
                response = api.put(f"/trials/{trial_id}/uploads/{name}", files=files)
                assert response.status_code == 201, response.text

    sign_in(page, stack)
    page.goto(f"/trials/{trial_id}")
    page.wait_for_selector("#videos .video-tile", timeout=UI_TIMEOUT_MS)
    page.wait_for_function(CAMERAS_READY, timeout=FIRST_LOAD_MS)
    frame = 70
    _scrub_to(page, frame)
    for name in names:
        shown = _png(page.evaluate(VIDEO_FRAME_PNG, name), cv2.IMREAD_COLOR).astype(float)
        assert shown.shape[:2] == (1920, 1080)
        capture = cv2.VideoCapture(str(DEMO_VIDEOS / f"{name}.mp4"))
        error = []
        while (decoded := capture.read())[0]:
            error.append(float(np.abs(decoded[1].astype(float) - shown).mean()))
        capture.release()
        nearest = int(np.argmin(error))
        assert nearest == frame, f"{name} shows frame {nearest}, not {frame}: {error[66:75]}"
    _save(page.locator("#videos-card").screenshot(), "videos-real-demo.png", artifacts_dir)
    assert script_errors(page) == []
