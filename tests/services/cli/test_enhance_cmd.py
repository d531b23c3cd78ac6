from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from pipeline.io.trc import read_trc
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS
from pipeline.synthetic.trials import synthesize_trial, write_trial
from services.cli.main import app


def test_enhance_writes_markers_and_keypoints(tmp_path: Path) -> None:
    trial = synthesize_trial("squat", 2, duration_s=1.0)
    files = write_trial(trial, tmp_path)
    out = tmp_path / "markers.trc"
    s = trial.subject
    args = [
        "enhance",
        str(files["keypoints"]),
        "--height",
        f"{s.height_m}",
        "--mass",
        f"{s.mass_kg}",
        "-o",
        str(out),
    ]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    markers = read_trc(out)
    assert markers.names == ANATOMICAL_MARKERS + KEYPOINTS
    err = np.linalg.norm(
        markers.select(ANATOMICAL_MARKERS).positions - trial.markers.positions, axis=2
    )
    assert np.nanmean(err) < 0.06  # v0.3 on our keypoint placement: about 40 mm


def test_bad_input_is_one_clear_line(tmp_path: Path) -> None:
    trial = synthesize_trial("static", 2, duration_s=1.0)
    files = write_trial(trial, tmp_path)
    args = [
        "enhance",
        str(files["keypoints"]),
        "--height",
        "175",
        "--mass",
        "70",
        "-o",
        str(tmp_path / "m.trc"),
    ]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 1
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert lines[0].startswith("error: height 175")
    assert "Traceback" not in result.output
    assert not (tmp_path / "m.trc").exists()


def test_missing_file_is_one_clear_line(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app,
        [
            "enhance",
            str(tmp_path / "nope.trc"),
            "--height",
            "1.7",
            "--mass",
            "70",
            "-o",
            str(tmp_path / "m.trc"),
        ],
    )
    assert result.exit_code == 1
    assert "error:" in result.output and "nope.trc" in result.output
