import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.enhancer import default_enhancer
from pipeline.stage_configs import DEFAULT_ENHANCER
from pipeline.synthetic.sessions import SessionConfig, write_session
from services.cli.main import app


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sess") / "s"
    write_session(
        root,
        SessionConfig(
            motions=("static", "squat", "sit_to_stand"),
            seed=21,
            duration_s=2.0,
            resolution=(960, 540),
        ),
    )
    return root


def test_process_from_video_to_kinematics(session_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["process", str(session_dir), "-o", str(out), "--pose", "stub", "--ik-workers", "2"]
    )
    assert result.exit_code == 0, result.output
    for trial in ("static", "squat", "sit_to_stand"):
        report = json.loads((out / trial / "report.json").read_text())
        assert report["status"] == "done"
        # enhancer.model 'auto', resolved from the stub's layout
        assert report["config"]["enhancer"]["model"] == "auto"
        assert report["steps"]["enhancement"]["layout"] == "body-25"
        assert report["versions"]["enhancer"] == default_enhancer("body-25") == DEFAULT_ENHANCER
        assert report["config"]["pose"] == {"model": "stub"}
        # the two dynamic trials ran side by side, sharing the two workers
        assert report["resources"]["ik_workers"] == (2 if trial == "static" else 1)
        assert {"pose:cam0", "pose:cam1", "triangulation", "enhancement"} <= set(report["seconds"])
        assert (out / trial / "keypoints.trc").is_file()
        assert (out / trial / "markers.trc").is_file()
    assert (out / "squat" / "kinematics.mot").is_file()
    ik = json.loads((out / "squat" / "report.json").read_text())["steps"]["ik"]
    assert ik["workers"] == 1 and ik["stitch_max_deg"] == 0.0
    assert (out / "model" / "scaled_lstm.osim").is_file()


def test_one_bad_trial_does_not_lose_the_others(session_dir: Path, tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    for item in session_dir.iterdir():
        if item.name != "output":
            (broken / item.name).symlink_to(item)
    (broken / "videos").unlink()
    (broken / "videos").mkdir()
    for trial in ("static", "squat", "sit_to_stand"):
        (broken / "videos" / trial).symlink_to(session_dir / "videos" / trial)
    (broken / "videos" / "squat").unlink()
    (broken / "videos" / "squat").mkdir()
    (broken / "videos" / "squat" / "cam0.mp4").write_bytes(b"not a video")
    (broken / "videos" / "squat" / "cam1.mp4").symlink_to(
        session_dir / "videos" / "squat" / "cam1.mp4"
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["process", str(broken), "-o", str(out), "--pose", "stub"])
    assert result.exit_code == 1
    assert "squat" in result.output and "cam0" in result.output
    bad = json.loads((out / "squat" / "report.json").read_text())
    assert bad["status"] == "failed" and bad["failed_step"] == "pose:cam0"
    good = json.loads((out / "sit_to_stand" / "report.json").read_text())
    assert good["status"] == "done"
    assert (out / "sit_to_stand" / "kinematics.mot").is_file()


def test_invalid_session_names_every_problem(tmp_path: Path) -> None:
    (tmp_path / "session.json").write_text(
        json.dumps(
            {
                "format": "markerflow-session",
                "version": 1,
                "subject": {"height_m": 1.7, "mass_kg": 900},
                "calibration": "missing.json",
                "trials": [],
            }
        )
    )
    result = CliRunner().invoke(app, ["process", str(tmp_path)])
    assert result.exit_code == 1
    assert "mass_kg 900" in result.output and "missing.json" in result.output
    assert "trials" in result.output and "Traceback" not in result.output
