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


def test_kinematics_command_writes_the_model_and_motion(
    trcs: tuple[Path, Path], tmp_path: Path
) -> None:
    static, walk = trcs
    args = [str(static), str(walk), "--height", "1.70", "--mass", "72", "-o", str(tmp_path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 0, result.output
    assert "factors 1.000-1.000" in result.output
    assert "IK on 20 frames: marker RMS mean" in result.output
    for name in ("scaled_lstm.osim", "walk.mot", "walk_marker_errors.sto", "walk_ik.log"):
        assert (tmp_path / name).is_file(), name


@pytest.mark.parametrize(
    ("height", "message"), [("3", "height 3 m is outside"), ("1.7", "No such file")]
)
def test_bad_input_is_one_error_line(
    trcs: tuple[Path, Path], tmp_path: Path, height: str, message: str
) -> None:
    static, walk = trcs
    trial = walk if height == "3" else tmp_path / "missing.trc"
    args = [str(static), str(trial), "--height", height, "--mass", "72", "-o", str(tmp_path)]
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], lines
