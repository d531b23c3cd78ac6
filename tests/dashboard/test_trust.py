"""How far to trust a run, in Chromium: a 4-camera keypoint session in which one camera was
turned 3 deg after calibration. The trial page names that camera at the top, with what to do,
and shades every joint angle with its stated 1-sigma."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.seeds import UNCERTAINTY_BENCH_SEED
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import UI_TIMEOUT_MS, script_errors, sign_in, wait_run_status

pytestmark = pytest.mark.browser


def _upload_and_process(stack: Stack, root: Path) -> tuple[int, int]:
    """The fault session through the API, processed; (the walk trial's id, its run's id)."""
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
            body = {"session_id": session_id, "name": trial["name"], "kind": trial["kind"]}
            trials[trial["name"]] = api.post("/trials", json=body).json()["id"]
            for camera, rel in trial["keypoints"].items():
                with (root / rel).open("rb") as fh:
                    url = f"/trials/{trials[trial['name']]}/uploads/{camera}"
                    response = api.put(url, files={"file": (f"{camera}.npz", fh)})
                    assert response.status_code == 201, response.text
        runs = api.post(f"/sessions/{session_id}/process", json={"sync": {"method": "none"}})
        assert runs.status_code == 202, runs.text
        walk = next(r for r in runs.json()["data"] if r["trial_id"] == trials["walk"])
    return trials["walk"], walk["id"]


def test_a_moved_camera_is_named_at_the_top_of_the_trial_page(
    page: Any, stack: Stack, artifacts_dir: Path, tmp_path: Path
) -> None:
    root = write_fault_session(
        tmp_path / "moved",
        Faults(pan_deg={"cam3": 3.0}),
        seed=UNCERTAINTY_BENCH_SEED + 500,
        n_cameras=4,
        motions=("walk",),
        duration_s=2.0,
        static_frames=150,
    )
    trial_id, run_id = _upload_and_process(stack, root)
    run = wait_run_status(stack, run_id, {"done", "failed"})
    assert run["status"] == "done", run
    sign_in(page, stack)
    page.goto(f"/trials/{trial_id}")
    page.wait_for_selector("#trust[data-flagged=true]", timeout=UI_TIMEOUT_MS)
    flag = page.locator("#trust li[data-reason=camera][data-camera=cam3]")
    assert flag.count() == 1
    assert "selection.cameras" in flag.inner_text() and "cam3 stands out" in flag.inner_text()
    page.wait_for_selector("#angles path.band", timeout=UI_TIMEOUT_MS)
    bands = page.locator("#angles path.band").evaluate_all(
        "els => els.map(e => e.getAttribute('d'))"
    )
    assert len(bands) >= 10 and all(d and d.count("Z") >= 1 for d in bands)
    # Each DOF's badge gives the 1-sigma the API states for it.
    stated = run["trust"]["dofs"]
    badge = page.locator("#angles .dof-badge[data-dof=knee_angle_r]")
    assert float(badge.get_attribute("data-sigma")) == pytest.approx(
        stated["knee_angle_r"]["sigma_deg"], abs=1e-3
    )
    page.screenshot(path=artifacts_dir / "trust-flagged.png", full_page=True)
    assert not script_errors(page), script_errors(page)
