"""The typer commands the lead registers: train fit/export, mocap to-coordinates."""

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from services.cli.mocap_cmd import mocap_app
from services.cli.train_cmd import train_app

RUNNER = CliRunner()


def test_fit_then_export(tiny_data: Path, tmp_path: Path) -> None:
    for part in ("body", "arm"):
        args = ["fit", "--data", str(tiny_data), "--out", str(tmp_path / part), "--part", part]
        res = RUNNER.invoke(train_app, [*args, "--arch", "linear", "--max-minutes", "0.01"])
        assert res.exit_code == 0, res.output
        assert (tmp_path / part / "best.pt").is_file() and "best_epoch" in res.output
    out = tmp_path / "model"
    res = RUNNER.invoke(
        train_app,
        ["export", "--body", str(tmp_path / "body" / "best.pt"),
         "--arm", str(tmp_path / "arm" / "best.pt"), "--out", str(out)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert np.load(out / "body" / "mean.npy").shape == (47,)
    assert (out / "arm" / "model.onnx").is_file()


def test_unknown_preset_is_a_friendly_error(tmp_path: Path) -> None:
    res = RUNNER.invoke(train_app, ["data", "--out", str(tmp_path), "--preset", "huge"])
    assert res.exit_code == 1 and "unknown preset" in res.output


def test_mocap_missing_file_is_a_friendly_error(tmp_path: Path) -> None:
    res = RUNNER.invoke(
        mocap_app, ["to-coordinates", str(tmp_path / "x.c3d"), "-o", str(tmp_path / "x.mot")]
    )
    assert res.exit_code == 1 and "no such C3D file" in res.output


def test_bench_enhancers_refuses_unknown_placements() -> None:
    from services.cli.main import app

    res = RUNNER.invoke(app, ["bench", "enhancers", "--quick", "--placements", "shifted,nope"])
    assert res.exit_code != 0 and "nope" in res.output and "v03_fitted" in res.output


def test_run_with_a_feature_set_records_it_from_cli_to_card(
    tiny_data: Path, tmp_path: Path
) -> None:
    """`train run --features`: the body is trained on that set, and the card, the manifest
    block and the model's widths all say so; the result runs without small toes."""
    import json
    import shutil

    from pipeline.markers import KEYPOINTS
    from pipeline.trajectories import MarkerTrajectories
    from training.evaluate import enhance_with, local_enhancer

    shutil.copytree(tiny_data, tmp_path / "data")  # the tiny preset's data: reused
    args = ["run", "--preset", "tiny", "--out", str(tmp_path), "--name", "t", "--no-bench"]
    res = RUNNER.invoke(train_app, [*args, "--features", "body-13-no-small-toe"])
    assert res.exit_code == 0, res.output
    model = tmp_path / "model" / "t" / "0.1"
    card = json.loads((model / "card.json").read_text())
    assert card["features"] == "body-13-no-small-toe"
    assert card["contract"]["body"]["input"] == "[batch, time, 41]"
    assert "RSmallToe" not in card["parts"]["body"]["features"]
    assert np.load(model / "body" / "mean.npy").shape == (41,)
    assert 'features = "body-13-no-small-toe"' in (tmp_path / "manifest_block.toml").read_text()
    enh = local_enhancer(model, "t", "0.1")
    names = tuple(n for n in KEYPOINTS if "SmallToe" not in n)
    kp = MarkerTrajectories.from_array(names, np.random.default_rng(0).normal(size=(20, 18, 3)), 60)
    assert enhance_with(enh, kp, 1.75, 70.0).positions.shape == (20, 43, 3)


def test_run_refuses_an_unknown_feature_set(tmp_path: Path) -> None:
    res = RUNNER.invoke(train_app, ["run", "--preset", "tiny", "--out", str(tmp_path),
                                    "--features", "body-14"])  # fmt: skip
    assert res.exit_code == 1 and "unknown feature set 'body-14'" in res.output
