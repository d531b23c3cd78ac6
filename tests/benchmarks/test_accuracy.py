"""The accuracy benchmark end to end on one short clip: real synthesis, enhancer and OpenSim,
with and without the static trial."""

import json
from pathlib import Path

from benchmarks.accuracy import CONDITIONS, AccuracyConfig, markdown_table, run, write_json


def test_one_motion_end_to_end(tmp_path: Path) -> None:
    config = AccuracyConfig(quick=True, quick_duration_s=1.0, motions=("walk",))
    result = run(config, workdir=tmp_path)
    walk = result["motions"]["walk"]
    assert set(walk) == set(CONDITIONS)
    # IK on the true markers recovers the true kinematics almost exactly.
    assert walk["true"]["rot_mean_deg"] < 1.0
    assert walk["true"]["trans_mean_mm"] < 2.0
    # With 18 mm noise, enhanced markers beat raw keypoints.
    assert walk["enhanced"]["rot_mean_deg"] < walk["keypoints"]["rot_mean_deg"]
    for cond in CONDITIONS:
        assert walk[cond]["rot_max_deg"] >= walk[cond]["rot_mean_deg"] > 0
        assert walk[cond]["seconds"] > 0
        assert len(walk[cond]["per_dof_deg"]) == 18
    assert result["overall"]["true"]["rot_mean_deg"] == walk["true"]["rot_mean_deg"]
    # Without its static trial, the walk is scaled on its own frames, and nearly as good.
    assert walk["no_static"]["scaled_on"]["method"] == "whole trial"
    assert walk["no_static"]["scaled_on"]["frames"] >= 10
    gap = result["no_static"]["motions"]["walk"]
    assert (
        gap["mean_delta_deg"]
        == walk["no_static"]["rot_mean_deg"] - walk["enhanced"]["rot_mean_deg"]
    )
    assert gap["mean_delta_deg"] < 2.0 and gap["dof"] in walk["enhanced"]["per_dof_deg"]
    assert result["no_static"]["met"] == gap["met"]
    table = markdown_table(result)
    assert "walk" in table and "Table II" in table and "Without a static trial" in table
    write_json(result, tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["config"]["noise_mm"] == 18.0
    assert (tmp_path / "walk" / "enhanced" / "walk.mot").is_file()
