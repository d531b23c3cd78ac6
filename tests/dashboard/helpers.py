"""Steps the browser tests share: signing in, filling the upload form, waiting on runs."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from pipeline.synthetic.sessions import SyntheticSession
from tests.dashboard.conftest import Stack

PROCESS_TIMEOUT_S = 300.0
UI_TIMEOUT_MS = 30_000


def sign_in(page: Any, stack: Stack) -> None:
    page.goto("/trials/1")  # any page: it sends us to sign in, then back
    page.wait_for_url(re.compile(r"/signin\?next="))
    page.fill("#token", stack.token)
    page.click("#signin-form button[type=submit]")
    page.wait_for_url(re.compile(r"/trials/1$"))


def script_errors(page: Any) -> list[str]:
    # The browser logs every 4xx as "Failed to load resource"; those are expected here.
    return [e for e in page.errors if "Failed to load resource" not in e]


def wait_until(check: Any, timeout_s: float, what: str, stack: Stack) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        result = check()
        if result:
            return result
        time.sleep(0.5)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}\n{stack.log_tail()}")


def run_failures(stack: Stack, session_id: int) -> str:
    """What went wrong in a session's runs, for a failing test's message."""
    lines = []
    with stack.api() as api:
        for trial in api.get("/trials", params={"session_id": session_id}).json()["data"]:
            for run in api.get(f"/trials/{trial['id']}/runs").json()["data"]:
                for step in run["steps"]:
                    if step["status"] == "failed":
                        lines.append(f"{trial['name']} run {run['id']} {step['name']}: ")
                        lines[-1] += str(step["error_message"])
                if run["error_message"]:
                    lines.append(f"{trial['name']} run {run['id']}: {run['error_message']}")
    return "\n".join(lines)


def session_row_status(page: Any, session_id: int) -> str | None:
    row = page.locator(f"#sessions tr[data-session-id='{session_id}']")
    return row.get_attribute("data-status") if row.count() else None


def distinct_colors(png: bytes) -> tuple[int, float]:
    """(number of distinct colors, standard deviation of the gray levels) of a PNG."""
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "the screenshot is not a PNG"
    colors = np.unique(image.reshape(-1, 3), axis=0)
    return len(colors), float(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY).std())


def fill_upload_form(
    page: Any, synthetic: SyntheticSession, videos: dict[str, dict[str, Path]]
) -> None:
    """Fill the new-session form with `synthetic`'s subject and calibration and `videos`
    ({trial name: {camera: path}}, static first)."""
    subject = synthetic.document["subject"]
    page.goto("/sessions/new")
    page.fill("#subject-name", "S01 squat")
    page.fill("#subject-height", f"{subject['height_m']:.2f}")
    page.fill("#subject-mass", f"{subject['mass_kg']:.1f}")
    page.set_input_files("#calibration", str(synthetic.root / "calibration.json"))
    page.wait_for_selector("#calibration-cameras:has-text('cam0, cam1')")
    rows = page.locator("[data-trial-row]")
    for i, (name, cameras) in enumerate(videos.items()):
        row = rows.nth(i)
        row.locator("input[name=trial-name]").fill(name)
        row.locator("select[name=trial-kind]").select_option("static" if i == 0 else "dynamic")
        for camera, path in cameras.items():
            row.locator(f"input[data-camera='{camera}']").set_input_files(str(path))


def trial_videos(synthetic: SyntheticSession) -> dict[str, dict[str, Path]]:
    return {
        trial["name"]: {cam: synthetic.root / rel for cam, rel in trial["videos"].items()}
        for trial in synthetic.document["trials"]
    }


def field_error(page: Any, input_selector: str) -> str:
    error_id = page.locator(input_selector).get_attribute("aria-describedby")
    return page.locator(f"#{error_id}").inner_text()


def wait_run_status(stack: Stack, run_id: int, statuses: set[str]) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        with stack.api() as api:
            run = api.get(f"/runs/{run_id}").json()
        return run if run["status"] in statuses else None

    return wait_until(check, PROCESS_TIMEOUT_S, f"run {run_id} to be {statuses}", stack)


def upload_session_via_api(stack: Stack, synthetic: SyntheticSession) -> dict[str, int]:
    """A session with the synthetic trials, uploaded but not processed; {trial name: id}."""
    subject = synthetic.document["subject"]
    calibration = (synthetic.root / "calibration.json").read_text()
    with stack.api() as api:
        subject_id = api.post(
            "/subjects",
            json={"name": "S02", "height_m": subject["height_m"], "mass_kg": subject["mass_kg"]},
        ).json()["id"]
        session = api.post(
            "/sessions", json={"subject_id": subject_id, "calibration": json.loads(calibration)}
        )
        session_id = session.json()["id"]
        ids = {}
        for trial in synthetic.document["trials"]:
            body = {"session_id": session_id, "name": trial["name"], "kind": trial["kind"]}
            ids[trial["name"]] = api.post("/trials", json=body).json()["id"]
            for camera, rel in trial["videos"].items():
                with (synthetic.root / rel).open("rb") as fh:
                    url = f"/trials/{ids[trial['name']]}/uploads/{camera}"
                    response = api.put(url, files={"file": (f"{camera}.mp4", fh, "video/mp4")})
                    assert response.status_code == 201, response.text
    return ids


def process_keypoint_session(
    stack: Stack, root: Path, settings: dict[str, Any], names: dict[str, str] | None = None
) -> dict[str, tuple[int, int]]:
    """A keypoint session folder (pipeline.synthetic.faults) through the API, uploaded and
    processed with ``settings``; {trial name: (trial id, run id)}. ``names`` renames trials by
    kind (the fault writer names every trial after its motion)."""
    doc = json.loads((root / "session.json").read_text())
    subject = doc["subject"]
    with stack.api() as api:
        body = {"name": "S03", "height_m": subject["height_m"], "mass_kg": subject["mass_kg"]}
        subject_id = api.post("/subjects", json=body).json()["id"]
        calibration = json.loads((root / doc["calibration"]).read_text())
        session_id = api.post(
            "/sessions", json={"subject_id": subject_id, "calibration": calibration}
        ).json()["id"]
        trials = {}
        for trial in doc["trials"]:
            name = (names or {}).get(trial["kind"], trial["name"])
            body = {"session_id": session_id, "name": name, "kind": trial["kind"]}
            trials[name] = api.post("/trials", json=body).json()["id"]
            for camera, rel in trial["keypoints"].items():
                with (root / rel).open("rb") as fh:
                    url = f"/trials/{trials[name]}/uploads/{camera}"
                    response = api.put(url, files={"file": (f"{camera}.npz", fh)})
                    assert response.status_code == 201, response.text
        runs = api.post(f"/sessions/{session_id}/process", json=settings)
        assert runs.status_code == 202, runs.text
        by_trial = {r["trial_id"]: r["id"] for r in runs.json()["data"]}
    return {name: (trial_id, by_trial[trial_id]) for name, trial_id in trials.items()}


def scrub_to(page: Any, frame: int) -> None:
    """Move the trial page's scrub bar to ``frame``, as a user's drag does."""
    page.evaluate(
        """(frame) => {
          const scrub = document.querySelector('#scrub');
          scrub.value = String(frame);
          scrub.dispatchEvent(new Event('input'));
        }""",
        frame,
    )
