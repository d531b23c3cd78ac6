"""The uncertainty step on whole synthetic sessions (OpenSim IK): a clean 4-camera rig is not
flagged and its re-solves cost about the trial's IK; a camera that follows another person is
flagged, naming it; with the step off, nothing is re-solved."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from pipeline.camera import load_cameras
from pipeline.config import RunConfig
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.stage_configs import SyncConfig, UncertaintyConfig
from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.seeds import UNCERTAINTY_BENCH_SEED
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import keypoints_2d
from pipeline.trajectories import MarkerTrajectories

pytestmark = pytest.mark.slow

SEED = UNCERTAINTY_BENCH_SEED + 600
CONFIG = RunConfig(sync=SyncConfig(method="none"), ik_workers=1)


def _session(root: Path) -> Path:
    return write_fault_session(
        root, Faults(), seed=SEED, n_cameras=4, motions=("walk",), duration_s=2.0, static_frames=150
    )


def _walk(root: Path, config: RunConfig = CONFIG) -> dict:
    reports = process_session(load_session(root), root / "out", config)
    assert reports["walk"]["status"] == "done", reports["walk"].get("error")
    return reports["walk"]


def test_a_clean_rig_is_trusted_and_a_camera_on_a_bystander_is_named(tmp_path: Path) -> None:
    clean = _walk(_session(tmp_path / "clean"))
    unc = clean["steps"]["uncertainty"]
    assert unc["flagged"] is False and unc["flags"] == [], unc["flags"]
    assert unc["variants"][:5] == ["baseline", *(f"without:cam{i}" for i in range(4))]
    # IK solves the budget's share of the trial's frames (uncertainty.ik_budget), to a frame
    # per variant.
    budget = CONFIG.uncertainty.ik_budget * unc["ik_frames_of_trial"]
    assert abs(unc["ik_frames"] - budget) <= len(unc["variants"]), (unc["ik_frames"], budget)
    written = json.loads((tmp_path / "clean" / "out" / "walk" / "uncertainty.json").read_text())
    assert written["dofs"] == unc["dofs"]
    assert all(v["bound95_deg"] > v["sigma_deg"] > 0 for v in unc["dofs"].values())

    # cam2 follows a bystander: another person walking 1.5 m to the side the whole trial.
    root = _session(tmp_path / "bystander")
    doc = json.loads((root / "session.json").read_text())
    cam2 = next(c for c in load_cameras(root / "calibration.json") if c.name == "cam2")
    other = synthesize_trial("walk", SEED + 1, duration_s=2.0).keypoints_clean
    moved = other.positions + [1.5, 0.0, 0.0]
    bystander = MarkerTrajectories(other.names, moved, other.rate_hz, other.times)
    pose = keypoints_2d(bystander, cam2, "bystander")
    write_keypoints_npz(root / doc["trials"][1]["keypoints"]["cam2"], pose)
    unc = _walk(root)["steps"]["uncertainty"]
    assert unc["flagged"] is True
    assert [f["camera"] for f in unc["flags"] if f["reason"] == "camera"] == ["cam2"], unc["flags"]
    assert unc["camera_used_fraction"]["cam2"] < 0.5
    assert "cam2" not in unc["cameras_re_solved"]
    # The run's result kept the views of cam2 that agreed: the rig with them is re-solved too.
    assert unc["variants"][-1] == "with:cam2"


def test_with_the_step_off_nothing_is_re_solved(tmp_path: Path) -> None:
    off = replace(CONFIG, uncertainty=UncertaintyConfig(mode="off"))
    walk = _walk(_session(tmp_path / "off"), off)
    assert walk["steps"]["uncertainty"] == {"mode": "off"}
    assert walk["seconds"]["uncertainty"] < 0.5
