"""What labs record: a 12-frame static trial, no static trial, hardware-synced cameras."""

from pathlib import Path

import pytest

from pipeline.config import RunConfig
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.stage_configs import SyncConfig
from pipeline.synthetic.faults import Faults, write_fault_session


@pytest.mark.slow
def test_a_12_frame_static_trial_scales_the_model(tmp_path: Path) -> None:
    root = write_fault_session(tmp_path / "s", Faults(), n_cameras=2, static_frames=12)
    session = load_session(root)
    config = RunConfig()
    reports = process_session(session, tmp_path / "out", config)
    static, walk = reports["static"], reports["walk"]
    # Each report holds the whole config, and it reads back as the config that ran.
    assert static["config"] == walk["config"] == config.to_dict()
    assert RunConfig.from_dict(walk["config"]) == config
    assert static["status"] == "done", static.get("error")
    assert walk["status"] == "done", walk.get("error")
    sync = static["steps"]["triangulation"]["sync"]["cam1"]
    assert sync["offset_frames"] == 0 and sync["status"] == "short"
    on = static["steps"]["scaling"]["scaled_on"]
    assert on["trial"] == "static" and 5 <= on["frames"] <= 12
    assert on["motion_mm"] < 15.0
    assert walk["steps"]["triangulation"]["sync"]["cam1"]["offset_frames"] == 0


@pytest.mark.slow
def test_no_static_trial_scales_on_the_dynamic_trials_standing_frames(tmp_path: Path) -> None:
    root = write_fault_session(tmp_path / "s", Faults(), n_cameras=2, sync="none")
    session = load_session(root)
    assert session.static_trial is None and session.sync == "none"
    reports = process_session(session, tmp_path / "out", RunConfig(sync=SyncConfig(method="none")))
    walk = reports["walk"]
    assert walk["status"] == "done", walk.get("error")
    assert walk["steps"]["triangulation"]["sync_method"] == "none"
    on = walk["steps"]["scaling"]["scaled_on"]
    assert on["trial"] == "walk" and on["kind"] == "dynamic" and on["method"] == "whole trial"
    assert on["level"] == "standing" and 10 <= on["frames"] <= on["frames_of"], on
    assert (tmp_path / "out" / "walk" / "kinematics.mot").is_file()
    assert walk["steps"]["ik"]["frames"] == walk["steps"]["triangulation"]["frames"]
