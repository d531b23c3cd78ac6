from pathlib import Path

from typer.testing import CliRunner

from pipeline.io.mot import read_mot
from services.cli.main import app


def test_demo_from_keypoints(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(app, ["demo", "--from-keypoints", "-o", str(out), "--seed", "3"])
    assert result.exit_code == 0, result.output
    assert "rotations, mean of 18 DOFs" in result.output
    mot = read_mot(out / "walk" / "kinematics.mot")
    truth = read_mot(out / "truth" / "walk" / "truth.mot")
    assert mot.values.shape[0] == truth.values.shape[0]
    assert (out / "opensim" / "scaled_lstm.osim").is_file()


def test_demo_from_video(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(app, ["demo", "-o", str(out), "--seed", "5"])
    assert result.exit_code == 0, result.output
    assert "sync walk:cam1" in result.output and "exact" in result.output
    assert (out / "session" / "videos" / "walk" / "cam0.mp4").is_file()
    assert (out / "session" / "output" / "walk" / "kinematics.mot").is_file()
