"""`markerflow synth trial|list` end to end (real OpenSim, short clips)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pipeline.io.trc import read_trc
from pipeline.markers import KEYPOINTS
from pipeline.synthetic.motions import MOTIONS
from services.cli.synth_cmd import synth_app

runner = CliRunner()


@pytest.mark.integration
def test_trial_writes_the_four_files(tmp_path):
    out = tmp_path / "walk"
    result = runner.invoke(
        synth_app,
        ["trial", str(out), "--motion", "walk", "--seed", "3", "--noise-mm", "5",
         "--duration-s", "0.5"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        "keypoints.trc", "markers.trc", "subject.json", "truth.mot"]  # fmt: skip
    meta = json.loads((out / "subject.json").read_text())
    assert meta["motion"] == "walk" and meta["seed"] == 3 and meta["noise_mm"] == 5.0
    assert read_trc(out / "keypoints.trc").names == KEYPOINTS


def test_unknown_motion_is_one_friendly_line(tmp_path):
    result = runner.invoke(synth_app, ["trial", str(tmp_path), "--motion", "fly", "--seed", "1"])
    assert result.exit_code == 1
    assert "unknown motion 'fly'" in result.output
    assert "Traceback" not in result.output


def test_list_shows_every_motion_and_its_distribution():
    result = runner.invoke(synth_app, ["list"])
    assert result.exit_code == 0, result.output
    for name, spec in MOTIONS.items():
        line = next(row for row in result.output.splitlines() if f" {name} " in row)
        assert (" in " in line) == spec.in_distribution
