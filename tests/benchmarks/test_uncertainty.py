"""`bench uncertainty`'s cases: a session processed once, then, from the kept workdir, only the
uncertainty step again, its result put into the kept report and read through the schema."""

from __future__ import annotations

import json
from pathlib import Path

from benchmarks.uncertainty import run_case
from pipeline.config import RunConfig


def test_a_kept_case_re_runs_only_the_uncertainty_step(tmp_path: Path) -> None:
    root = tmp_path / "2-clean-walk-5"
    first = run_case(root, 2, "clean", "walk", 5, RunConfig())
    assert first and all("error" not in r for r in first), first[:1]
    assert {r["cameras_re_solved"] for r in first} == {2}
    assert all(r["bound95_deg"] > r["sigma_deg"] > 0 for r in first)
    # Spoil the kept report's uncertainty: the rows must come from the step run again.
    report = root / "out" / "walk" / "report.json"
    doc = json.loads(report.read_text())
    doc["steps"]["uncertainty"] = {"mode": "off"}
    report.write_text(json.dumps(doc))
    mot = root / "out" / "walk" / "kinematics.mot"
    mot_written = mot.stat().st_mtime_ns
    again = run_case(root, 2, "clean", "walk", 5, RunConfig())
    assert mot.stat().st_mtime_ns == mot_written  # not processed again
    assert again == first
