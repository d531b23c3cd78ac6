"""The trial page of Pose2Sim's real demo, processed with the real pose model (BlazePose,
`pose: auto`), no static trial and no height: four portrait videos side by side, and on each
the browser shows the frame the keypoints were found on, and draws a ring on each."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from models.registry import load_registry
from services.cli.sample_cmd import DEMO_ENTRY, build_pose2sim_demo
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    UI_TIMEOUT_MS,
    run_failures,
    script_errors,
    sign_in,
    wait_run_status,
)
from tests.dashboard.test_videos import (
    FIRST_LOAD_MS,
    TILE_STATE,
    VIDEO_FRAME_PNG,
    _png,
    _ring_hits,
    _save,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]

CAMERAS = ("cam01", "cam02", "cam03", "cam04")
FOUR_READY = """() => {
  const videos = [...document.querySelectorAll('#videos video')];
  return videos.length === 4 && videos.every((v) => v.readyState >= 2 && !v.seeking && !v.error);
}"""


def _demo(tmp: Path) -> Path:
    entry = load_registry().get(DEMO_ENTRY)
    if not entry.installed():
        pytest.skip(f"the {DEMO_ENTRY} sample is not installed: run `markerflow models fetch`")
    build_pose2sim_demo(entry, tmp / "session")
    return tmp / "session"


def _upload(stack: Stack, root: Path) -> tuple[int, int]:
    calibration = (root / "calibration.json").read_text()
    with stack.api() as api:
        subject = api.post("/subjects", json={"name": "demo", "mass_kg": 70.0}).json()
        assert subject["height_m"] is None
        body = {"subject_id": subject["id"], "calibration": json.loads(calibration)}
        session_id = api.post("/sessions", json=body).json()["id"]
        body = {"session_id": session_id, "name": "Demo_SinglePerson", "kind": "dynamic"}
        trial_id = api.post("/trials", json=body).json()["id"]
        for cam in CAMERAS:
            with (root / "videos" / f"{cam}.mp4").open("rb") as fh:
                files = {"file": (f"{cam}.mp4", fh, "video/mp4")}
                response = api.put(f"/trials/{trial_id}/uploads/{cam}", files=files)
                assert response.status_code == 201, response.text
    return session_id, trial_id


def test_real_demo_trial_page(page: Any, stack: Stack, tmp_path: Path, artifacts_dir: Path) -> None:
    root = _demo(tmp_path)
    session_id, trial_id = _upload(stack, root)
    with stack.api() as api:
        queued = api.post(f"/sessions/{session_id}/process", json={"pose": {"model": "auto"}})
        assert queued.status_code == 202, queued.text
        run_id = queued.json()["data"][0]["id"]
    run = wait_run_status(stack, run_id, {"done", "failed"})
    assert run["status"] == "done", run_failures(stack, session_id)
    with stack.api() as api:
        served = {c["camera"]: c for c in api.get(f"/runs/{run_id}/keypoints-2d").json()["cameras"]}

    sign_in(page, stack)
    page.goto(f"/trials/{trial_id}")
    page.wait_for_selector("#videos .video-tile", timeout=UI_TIMEOUT_MS)
    page.wait_for_function(FOUR_READY, timeout=FIRST_LOAD_MS)
    target = 40
    page.evaluate(
        """(frame) => {
          const scrub = document.querySelector('#scrub');
          scrub.value = String(frame);
          scrub.dispatchEvent(new Event('input'));
        }""",
        target,
    )
    page.wait_for_function(FOUR_READY, timeout=UI_TIMEOUT_MS)
    for cam in CAMERAS:
        state = page.evaluate(TILE_STATE, cam)
        frame = served[cam]["first_frame"] + target
        assert state["frame"] == frame and state["videoHeight"] == 1920 > state["videoWidth"]
        shown = _png(page.evaluate(VIDEO_FRAME_PNG, cam), cv2.IMREAD_COLOR)
        # The browser shows the very frame the keypoints were found on...
        capture = cv2.VideoCapture(str(root / "videos" / f"{cam}.mp4"))
        error = {}
        for i in range(frame + 4):
            ok_read, decoded = capture.read()
            assert ok_read, (cam, i)
            if i >= frame - 3:
                error[i] = float(np.abs(decoded.astype(float) - shown.astype(float)).mean())
        capture.release()
        assert min(error, key=error.get) == frame, (cam, frame, error)
        # ...and draws a ring on each keypoint of it.
        kp = np.array(
            [[np.nan if x is None else x for x in k] for k in served[cam]["keypoints"][frame]]
        )
        ok = kp[:, 2] > 0.5
        assert ok.sum() >= 15, (cam, kp[:, 2].round(2))
        hits = [_ring_hits(state, u, v) for u, v in kp[ok, :2]]
        assert np.mean(np.array(hits) >= 0.75) > 0.9, (cam, hits)
    page.evaluate("document.querySelector('#videos-card').scrollIntoView({block: 'start'})")
    page.wait_for_timeout(300)
    _save(page.locator("#videos-card").screenshot(), "real-demo-overlay.png", artifacts_dir)
    _save(page.screenshot(full_page=True), "real-demo-trial-page.png", artifacts_dir)
    assert "height estimated" in page.locator("body").inner_text()
    assert script_errors(page) == []
