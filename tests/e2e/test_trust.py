"""How far to trust a run, over real HTTP: a 4-camera keypoint session in which one camera was
turned 3 deg after calibration is flagged, naming that camera, in the run, the trial and the
report; the same session with the camera in place is not flagged."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.seeds import UNCERTAINTY_BENCH_SEED
from services.client import Client
from tests.e2e.conftest import RUN_TIMEOUT_S, E2EStack

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _upload(api: Client, root: Path) -> dict[str, int]:
    doc = json.loads((root / "session.json").read_text())
    subj = doc["subject"]
    subject = api.create_subject("faults", subj["height_m"], subj["mass_kg"])
    calibration = json.loads((root / doc["calibration"]).read_text())
    session = api.create_session(subject["id"], calibration)
    trials = {}
    for t in doc["trials"]:
        trial = api.create_trial(session["id"], t["name"], t["kind"])
        for cam, rel in t["keypoints"].items():
            assert api.upload(trial["id"], cam, root / rel)["kind"] == "keypoints"
        trials[t["name"]] = trial["id"]
    trials["session"] = session["id"]
    return trials


def _processed_walk(api: Client, root: Path, tmp: Path) -> tuple[dict[str, Any], ...]:
    ids = _upload(api, root)
    # The fault sessions are hardware-synced: sync "none", as their session.json says.
    page = api.request(
        "POST", f"/sessions/{ids['session']}/process", json={"sync": {"method": "none"}}
    )
    assert page.status_code == 202, page.text
    runs = api.wait_runs([r["id"] for r in page.json()["data"]], timeout_s=RUN_TIMEOUT_S)
    assert all(r["status"] == "done" for r in runs), runs
    walk = next(r for r in runs if r["trial_id"] == ids["walk"])
    files = api.download_run(walk["id"], tmp)
    report = json.loads(files["report_json"].read_text())
    unc = json.loads(files["uncertainty_json"].read_text())
    return walk, api.trial(ids["walk"]), report, unc


def test_a_moved_camera_is_flagged_and_a_clean_rig_is_not(
    embedded_stack: E2EStack, tmp_path: Path
) -> None:
    _, token = embedded_stack.user()
    seed = UNCERTAINTY_BENCH_SEED + 500
    common = dict(seed=seed, n_cameras=4, motions=("walk",), duration_s=2.0, static_frames=150)
    moved = write_fault_session(tmp_path / "moved", Faults(pan_deg={"cam3": 3.0}), **common)
    clean = write_fault_session(tmp_path / "clean", Faults(), **common)
    with embedded_stack.client(token) as api:
        run, trial, report, unc = _processed_walk(api, moved, tmp_path / "moved-out")
        trust = run["trust"]
        assert trust["flagged"] is True, trust
        cameras = [f["camera"] for f in trust["flags"] if f["reason"] == "camera"]
        assert cameras == ["cam3"], trust["flags"]
        assert "selection.cameras" in trust["flags"][0]["message"]
        assert trial["trust"] == trust  # the trial shows its current run's trust
        assert report["steps"]["uncertainty"]["flags"] == unc["flags"] == trust["flags"]
        assert set(trust["dofs"]) >= {"knee_angle_r", "hip_flexion_l", "ankle_angle_r"}
        assert all(v["bound95_deg"] > v["sigma_deg"] > 0 for v in trust["dofs"].values())

        run, trial, report, unc = _processed_walk(api, clean, tmp_path / "clean-out")
        assert run["trust"]["flagged"] is False, run["trust"]
        assert trial["trust"]["flagged"] is False
        # A camera left out moves the clean rig's angles by little.
        assert max(unc["camera_effect_deg"].values()) < 3.0, unc["camera_effect_deg"]
