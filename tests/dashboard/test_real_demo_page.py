"""The trial page of Pose2Sim's real demo, processed with the real pose model (BlazePose,
`pose: auto`), no static trial and no height: four portrait videos side by side, and on each
the browser shows the frame the keypoints were found on, and draws a ring on each; and the
scaled OpenSim skeleton in the 3D view, drawn where the run's body transforms put each bone,
on the clock the videos and the plots share, with nothing fetched from another origin. The
demo is processed once for the module."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, NamedTuple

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
    scrub_to,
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


class DemoRun(NamedTuple):
    root: Path
    session_id: int
    trial_id: int
    run_id: int


@pytest.fixture(scope="module")
def demo_run(stack: Stack, tmp_path_factory: pytest.TempPathFactory) -> DemoRun:
    """The demo uploaded and processed (BlazePose, several minutes): once for the module."""
    root = _demo(tmp_path_factory.mktemp("real-demo"))
    session_id, trial_id = _upload(stack, root)
    with stack.api() as api:
        queued = api.post(f"/sessions/{session_id}/process", json={"pose": {"model": "auto"}})
        assert queued.status_code == 202, queued.text
        run_id = queued.json()["data"][0]["id"]
    run = wait_run_status(stack, run_id, {"done", "failed"})
    assert run["status"] == "done", run_failures(stack, session_id)
    return DemoRun(root, session_id, trial_id, run_id)


def test_real_demo_trial_page(
    page: Any, stack: Stack, demo_run: DemoRun, artifacts_dir: Path
) -> None:
    root, _, trial_id, run_id = demo_run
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


# --- the OpenSim skeleton -----------------------------------------------------------------------

#: Bodies whose rendered origins are checked against kinematics_bodies.json.
BODIES = ("pelvis", "femur_r", "femur_l", "tibia_r", "tibia_l", "hand_r", "hand_l")
POSITION_TOLERANCE_M = 1e-3
SKELETON_LOADED = "() => window.__skeleton?.loaded() && window.__skeleton.meshCount() > 0"
#: One snapshot, taken between two clock ticks: the frame the skeleton draws, the time the
#: plots' cursor marks, and where each body's object is in the three.js scene (matrixWorld).
SKELETON_STATE = """(bodies) => {
  const s = window.__skeleton;
  const cursor = document.querySelector('#angles line.cursor');
  return {
    frame: s.frame(), meshes: s.meshCount(), scrub: Number(document.querySelector('#scrub').value),
    cursorT: cursor?.dataset.t === undefined ? null : Number(cursor.dataset.t),
    positions: Object.fromEntries(bodies.map((b) => [b, s.bodyWorldPosition(b)])),
  };
}"""
#: The 3D view's pixels as a PNG data URL, from its canvas (preserveDrawingBuffer).
VIEWER_PIXELS = """() => {
  const src = document.querySelector('#viewer canvas');
  const c = document.createElement('canvas');
  c.width = src.width;
  c.height = src.height;
  c.getContext('2d').drawImage(src, 0, 0);
  return c.toDataURL('image/png');
}"""


def _bodies_document(stack: Stack, run_id: int) -> dict[str, Any]:
    with stack.api() as api:
        listed = api.get(f"/runs/{run_id}/artifacts").json()["data"]
        artifact = next((a for a in listed if a["kind"] == "body_transforms"), None)
        assert artifact, f"run {run_id} has no body_transforms: {sorted(a['kind'] for a in listed)}"
        doc: dict[str, Any] = api.get(f"/artifacts/{artifact['id']}/download").json()
    assert doc["schema"] == 1 and doc["bodies"], doc.keys()
    return doc


def _translation(doc: dict[str, Any], body: str, frame: int) -> list[float] | None:
    entry = next(b for b in doc["bodies"] if b["name"] == body)
    xyz = entry["translation"][3 * frame : 3 * frame + 3]
    return None if None in xyz else xyz


def _check_drawn(state: dict[str, Any], doc: dict[str, Any]) -> float:
    """The skeleton draws the frame at the plot cursor's time, each body where the file puts
    it at that frame (a frame IK skipped: hidden); returns the largest offset (m)."""
    times = np.array(doc["times"])
    assert state["cursorT"] is not None, state
    nearest = int(np.argmin(np.abs(times - state["cursorT"])))
    within = abs(times[nearest] - state["cursorT"]) <= 0.5 / doc["rate_hz"] + 1e-6
    expected_frame = nearest if within else -1
    assert state["frame"] == expected_frame, (state["frame"], nearest, state["cursorT"])
    worst = 0.0
    for body, drawn in state["positions"].items():
        expected = None if state["frame"] < 0 else _translation(doc, body, state["frame"])
        if expected is None:
            assert drawn is None, (body, state["frame"], drawn)
            continue
        assert drawn is not None, (body, state["frame"])
        off = float(np.abs(np.subtract(drawn, expected)).max())
        assert off < POSITION_TOLERANCE_M, f"{body} frame {state['frame']}: {off * 1e3:.3f} mm off"
        worst = max(worst, off)
    return worst


def _magenta_pixels(page: Any) -> int:
    """Pixels of the 3D view in the highlight's hue (magenta; not the keypoints' blue, the
    markers' orange or the bones' ivory)."""
    rgb = _png(page.evaluate(VIEWER_PIXELS), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(((r > 120) & (b > 70) & (g < 0.6 * r) & (g < 0.8 * b)).sum())


def _playing_state(page: Any, timing: dict[str, float], past: int) -> dict[str, Any]:
    """SKELETON_STATE plus the first video's frame (in clock frames: minus its first_frame),
    taken once that video plays past clock frame `past` (four 1080x1920 videos decode slowly
    on a loaded machine, and until the first one answers the clock runs on its own)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    predicate = f"""(a) => {{
      const v = document.querySelector('#videos video');
      const videoFrame = Math.floor(v.currentTime * a.fps + 1e-6) - a.first;
      if (v.paused || v.seeking || v.readyState < 3 || videoFrame <= a.past) return null;
      return {{ ...({SKELETON_STATE})(a.bodies), videoFrame }};
    }}"""
    args = {**timing, "past": past, "bodies": BODIES}
    try:
        return page.wait_for_function(predicate, arg=args, timeout=FIRST_LOAD_MS).json_value()
    except PlaywrightTimeout:
        videos = page.evaluate(
            """() => [...document.querySelectorAll('#videos video')].map(
              (v) => ({paused: v.paused, ready: v.readyState, t: v.currentTime}))"""
        )
        pytest.fail(f"the first video did not play past clock frame {past}: {videos}")


def test_real_demo_skeleton(
    page: Any, stack: Stack, demo_run: DemoRun, artifacts_dir: Path
) -> None:
    doc = _bodies_document(stack, demo_run.run_id)
    requests: list[str] = []
    page.on("request", lambda request: requests.append(request.url))
    sign_in(page, stack)
    page.goto(f"/trials/{demo_run.trial_id}")
    page.wait_for_function(SKELETON_LOADED, timeout=FIRST_LOAD_MS)
    page.wait_for_function(FOUR_READY, timeout=FIRST_LOAD_MS)
    meshes = page.evaluate("() => window.__skeleton.meshCount()")
    assert meshes >= len(doc["bodies"]), meshes
    assert page.locator("#viewer").get_attribute("data-skeleton-meshes") == str(meshes)

    # 1) scrubbing: the frame drawn is the cursor's, every bone where the file says
    n_frames = int(page.locator("#scrub").get_attribute("max")) + 1
    offsets = []
    for target in (5, n_frames // 2, n_frames - 3):
        scrub_to(page, target)
        state = page.evaluate(SKELETON_STATE, BODIES)
        assert state["scrub"] == target
        offsets.append(_check_drawn(state, doc))

    # 2) playing: the first video drives the clock, and the skeleton moves with it
    scrub_to(page, 0)
    page.wait_for_function(FOUR_READY, timeout=UI_TIMEOUT_MS)
    before = page.evaluate(SKELETON_STATE, BODIES)
    camera = page.locator("#videos .video-tile").first.get_attribute("data-camera")
    with stack.api() as api:
        served = api.get(f"/runs/{demo_run.run_id}/keypoints-2d").json()["cameras"]
    cam = next(c for c in served if c["camera"] == camera)
    page.click("#play")
    playing = _playing_state(page, {"fps": cam["fps"], "first": cam["first_frame"]}, 15)
    page.click("#play")
    # While playing, the skeleton is the clock's frame (the cursor's), checked next; the clock
    # following the videos is the video panel's (tests/dashboard/test_videos.py): on a loaded
    # machine it may trail the first video by tens of frames before it seeks it back.
    assert playing["frame"] == playing["scrub"], playing
    offsets.append(_check_drawn(playing, doc))
    moved = max(
        float(np.linalg.norm(np.subtract(playing["positions"][b], before["positions"][b])))
        for b in BODIES
        if playing["positions"][b] and before["positions"][b]
    )
    assert moved > 0.01, f"no body moved more than 1 cm over {playing['frame']} frames"

    # 3) a click on a joint-angle plot moves the clock there and highlights that joint
    page.wait_for_function(FOUR_READY, timeout=UI_TIMEOUT_MS)
    unlit = _magenta_pixels(page)
    plot = page.locator("#angles [data-plot=knee_angle] svg")
    plot.scroll_into_view_if_needed()
    box = plot.bounding_box()
    plot.click(position={"x": box["width"] * 0.3, "y": box["height"] / 2})
    clicked = page.evaluate(SKELETON_STATE, BODIES)
    offsets.append(_check_drawn(clicked, doc))
    assert clicked["frame"] != playing["frame"]
    assert sorted(page.evaluate("() => window.__skeleton.highlighted()")) == ["tibia_l", "tibia_r"]
    assert page.locator("#angles [data-plot=knee_angle]").get_attribute("data-selected") == "true"
    lit = _magenta_pixels(page)
    assert lit > unlit + 30, (unlit, lit)

    # 4) the skeleton is a layer: off, the view loses its bones
    page.evaluate("window.scrollTo(0, 0)")
    shown = _png(page.evaluate(VIEWER_PIXELS), cv2.IMREAD_COLOR).astype(int)
    page.uncheck("input[data-layer=skeleton]")
    hidden = _png(page.evaluate(VIEWER_PIXELS), cv2.IMREAD_COLOR).astype(int)
    changed = int((np.abs(shown - hidden).sum(axis=2) > 60).sum())
    assert changed > 300, changed
    assert page.evaluate("() => window.__skeleton.bodyWorldPosition('pelvis')") is None
    page.check("input[data-layer=skeleton]")

    # the screenshot: the skeleton over the real sample, beside its videos, in one tall
    # viewport (paused videos outside the viewport may be drawn black by a full-page capture)
    union = """() => {
      const boxes = [document.querySelector('#viewer').closest('section'),
        document.querySelector('#videos-card')].map((el) => el.getBoundingClientRect());
      const top = Math.min(...boxes.map((b) => b.top)) + window.scrollY;
      const bottom = Math.max(...boxes.map((b) => b.bottom)) + window.scrollY;
      return { x: 0, y: top, width: document.documentElement.clientWidth, height: bottom - top };
    }"""
    clip = page.evaluate(union)
    size = page.viewport_size
    page.set_viewport_size({"width": size["width"], "height": int(clip["y"] + clip["height"]) + 8})
    page.evaluate("window.scrollTo(0, 0)")
    page.wait_for_function(FOUR_READY, timeout=UI_TIMEOUT_MS)
    page.wait_for_timeout(500)
    _save(page.screenshot(clip=page.evaluate(union)), "real-demo-skeleton.png", artifacts_dir)
    page.set_viewport_size(size)
    measured = {
        "meshes": meshes,
        "frames": n_frames,
        "max_offset_mm": max(offsets) * 1e3,
        "moved_m": moved,
        "highlight_px": [unlit, lit],
        "skeleton_px": changed,
    }
    (artifacts_dir / "real-demo-skeleton.json").write_text(json.dumps(measured, indent=2))

    # offline: every request went to the app's own origin (bones included)
    foreign = [u for u in requests if not u.startswith((stack.url + "/", "data:", "blob:"))]
    assert foreign == []
    assert any(u.startswith(f"{stack.url}/geometry/") for u in requests)
    assert script_errors(page) == []
