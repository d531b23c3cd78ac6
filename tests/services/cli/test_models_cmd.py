import shlex
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.pose.cards import IMAGENET_MEAN, IMAGENET_STD, get_pose_model
from pipeline.pose.layouts import COCO_WHOLEBODY_133, HALPE_26
from pipeline.pose.topdown import TopDownPoseEstimator
from pipeline.synthetic import pose_scenes as synthetic
from services.cli.main import app


def test_models_list_shows_verified_models() -> None:
    result = CliRunner().invoke(app, ["models", "list"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "opencap-v0.3" in result.output and "pose2sim-simple" in result.output
    assert "missing" not in result.output and "corrupt" not in result.output


def test_models_list_names_the_fetch_of_an_on_request_model(tmp_path: Path) -> None:
    env = {"COLUMNS": "300", "MARKERFLOW_MODELS_DIR": str(tmp_path)}
    result = CliRunner().invoke(app, ["models", "list", "--no-verify"], env=env)
    assert result.exit_code == 0, result.output
    heavy = next(line for line in result.output.splitlines() if "blazepose-heavy" in line)
    assert "not fetched (on request: markerflow models fetch blazepose-heavy)" in heavy


def test_models_fetch_is_idempotent() -> None:
    result = CliRunner().invoke(app, ["models", "fetch"])
    assert result.exit_code == 0, result.output
    assert "already installed and verified" in result.output


# docs/models.md's commands for registering models made elsewhere (RTMPose SimCC, HRNet
# heatmaps), run as written on tiny stand-ins with the same inputs and outputs.
README_ADD_POSE = {
    "rtmpose-m_halpe26.onnx": (
        "models add-pose rtmpose-m_halpe26.onnx --layout halpe-26 --name rtmpose-m-halpe26 "
        "--license Apache-2.0 --source mmpose:rtmpose-m_8xb512-700e_body8-halpe26-256x192"
    ),
    "hrnet-w48_wholebody.onnx": (
        "models add-pose hrnet-w48_wholebody.onnx --layout coco-wholebody-133 --name hrnet-w48 "
        "--output heatmap --license Apache-2.0 "
        "--source mmpose:td-hm_hrnet-w48_dark-8xb32-210e_coco-wholebody-384x288"
    ),
}


def test_readme_add_pose_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path / "assets"))
    monkeypatch.chdir(tmp_path)
    args = (IMAGENET_MEAN, IMAGENET_STD)
    synthetic.build_simcc_model(tmp_path / "rtmpose-m_halpe26.onnx", HALPE_26, (192, 256), *args)
    synthetic.build_heatmap_model(
        tmp_path / "hrnet-w48_wholebody.onnx", COCO_WHOLEBODY_133, (192, 256), *args
    )
    readme = (Path(__file__).parents[3] / "docs" / "models.md").read_text()
    for command in README_ADD_POSE.values():
        assert f"markerflow {command}" in readme  # the page shows exactly this
        result = CliRunner().invoke(app, shlex.split(command))
        assert result.exit_code == 0, result.output
    rtm, hrnet = get_pose_model("rtmpose-m-halpe26"), get_pose_model("hrnet-w48")
    assert (rtm.layout, rtm.output, rtm.simcc_split_ratio, rtm.input_size) == (
        "halpe-26", "simcc", 2.0, (192, 256)
    )  # fmt: skip
    assert (hrnet.layout, hrnet.output) == ("coco-wholebody-133", "heatmap")
    assert rtm.license == "Apache-2.0" and rtm.source.startswith("mmpose:")
    # Registered: `--pose rtmpose-m-halpe26` now runs it
    frame = np.zeros((256, 192, 3), np.uint8)
    assert TopDownPoseEstimator(rtm).estimate([frame]).keypoints.shape == (1, 26, 3)
