"""`markerflow kinematics` through typer's CliRunner, on small TRCs of a known subject."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pipeline.io.trc import write_trc
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT
from pipeline.opensim.model import add_markers, load_model, marker_positions
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates, MarkerTrajectories
from services.cli.kinematics_cmd import kinematics


@pytest.fixture(scope="module")
def trcs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """static.trc (1.2 s still) and walk.trc (20 frames) of the unscaled generic subject."""
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    model = add_markers(load_model(lstm.model), lstm.markers, body25.markers)
    names = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)
    out = tmp_path_factory.mktemp("trcs")
    t = np.arange(36) / 30.0
    still = Coordinates(("pelvis_ty",), np.full((36, 1), 0.94), t)
    s = np.sin(2 * np.pi * t[:20])[:, None]
    walk = Coordinates(("hip_flexion_r", "knee_angle_r"), np.hstack([20 * s, 30 + 20 * s]), t[:20])
    paths = []
    for name, coords in (("static", still), ("walk", walk)):
        traj = marker_positions(model, coords, names, 30.0)
        traj = MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, traj.positions, 30.0, traj.times)
        paths.append(write_trc(out / f"{name}.trc", traj))
    return paths[0], paths[1]


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command()(kinematics)
    return app


@pytest.mark.parametrize(
    ("form", "scaled_on"),
    [
        ("options", "scaled on static.trc 0."),
        ("positional", "scaled on static.trc 0."),  # the older STATIC TRIAL form
        ("no static", "scaled on walk.trc (no static trial) 0."),
        ("trial argument, no static", "scaled on walk.trc (no static trial) 0."),
    ],
)
def test_kinematics_command_writes_the_model_and_motion(
    trcs: tuple[Path, Path], tmp_path: Path, form: str, scaled_on: str
) -> None:
    static, walk = trcs
    files = {
        "options": ["--static", str(static), "--trial", str(walk)],
        "positional": [str(static), str(walk)],
        "no static": ["--trial", str(walk)],
        "trial argument, no static": [str(walk)],
    }[form]
    args = [*files, "--height", "1.70", "--mass", "72", "-o", str(tmp_path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 0, result.output
    assert scaled_on in result.output
    # the generic subject's own markers: every segment scales by 1 (within 1% on frames
    # of a walk), to the subject's height
    low, high = map(float, result.output.split("factors ")[1].split(",")[0].split("-"))
    tolerance = 0.01 if "no static" in form else 0.0005
    assert 1 - tolerance <= low <= high <= 1 + tolerance, result.output
    assert "implied height 1.70 m" in result.output
    assert "IK on 20 frames: marker RMS mean" in result.output
    for name in ("scaled_lstm.osim", "walk.mot", "walk_marker_errors.sto", "walk_ik.log"):
        assert (tmp_path / name).is_file(), name
    if "no static" in form:  # scaled on frames of the walk itself
        start, end = result.output.split("(no static trial) ")[1].split(" s:")[0].split("-")
        assert 0 <= float(start) < float(end) <= 19 / 30 + 1e-6


@pytest.mark.parametrize(
    ("files", "message"),
    [
        ([], "which trial? add --trial TRIAL.trc"),
        (["a.trc", "b.trc", "c.trc"], "at most two files"),
        (["a.trc", "--trial", "b.trc"], "either as an argument or as --trial"),
        (["a.trc", "b.trc", "--static", "c.trc"], "with --static give only the trial"),
    ],
)
def test_ambiguous_trials_are_usage_errors(tmp_path: Path, files: list[str], message: str) -> None:
    args = [*files, "--height", "1.7", "--mass", "72", "-o", str(tmp_path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 2
    text = " ".join(result.output.replace("│", " ").split())  # unwrapped from rich's box
    assert message in text, result.output


@pytest.mark.parametrize(
    ("height", "message"), [("3", "height 3 m is outside"), ("1.7", "No such file")]
)
def test_bad_input_is_one_error_line(
    trcs: tuple[Path, Path], tmp_path: Path, height: str, message: str
) -> None:
    static, walk = trcs
    trial = walk if height == "3" else tmp_path / "missing.trc"
    args = ["--static", str(static), "--trial", str(trial), "--height", height, "--mass", "72"]
    args += ["-o", str(tmp_path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], lines
