"""bench enhancers end to end on one short clip and a few test windows."""

import json
from pathlib import Path

from benchmarks.enhancers import EnhancersBenchConfig, markdown_table, run, summarize, write_json


def test_one_motion_json_shape(tmp_path: Path) -> None:
    cfg = EnhancersBenchConfig(
        quick=True,
        quick_duration_s=1.0,
        enhancers=("opencap-v0.3",),
        motions=("walk",),
        test_windows=8,
    )
    result = run(cfg, workdir=tmp_path)
    assert result["reference"] == "opencap-v0.3"
    v03 = result["enhancers"]["opencap-v0.3"]
    assert set(v03["test_rmse_mm"]) == {"body", "arm"}
    assert 5.0 < v03["test_rmse_mm"]["body"] < 100.0
    kin = v03["kinematics"]
    assert set(kin) == {"in_distribution", "overall"}  # walk is in-distribution only
    for k in ("rot_mean_deg", "rot_max_deg", "trans_mean_mm"):
        assert kin["overall"][k] > 0
    assert kin["overall"]["rot_max_deg"] >= kin["overall"]["rot_mean_deg"]
    table = markdown_table(result)
    assert "opencap-v0.3 (reference)" in table and "in-dist" in table
    write_json(result, tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["config"]["test_windows"] == 8


def test_failed_motions_are_counted_not_averaged() -> None:
    rows = {
        "walk": {"rot_mean_deg": 2.0, "rot_max_deg": 4.0, "trans_mean_mm": 10.0},
        "supine": {"error": "scaling failed"},
        "prone": {"rot_mean_deg": 4.0, "rot_max_deg": 9.0, "trans_mean_mm": 20.0},
    }
    s = summarize(rows)
    assert s["overall"]["failed"] == 1 and s["overall"]["rot_mean_deg"] == 3.0
    assert s["in_distribution"]["rot_max_deg"] == 4.0
    assert s["out_of_distribution"]["rot_max_deg"] == 9.0
