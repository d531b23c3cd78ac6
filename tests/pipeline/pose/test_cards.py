import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from models.registry import sha256_of
from pipeline.errors import PoseModelError, UnknownLayoutError
from pipeline.pose.cards import (
    ADD_POSE_HINT,
    IMAGENET_MEAN,
    IMAGENET_STD,
    add_detector_model,
    add_pose_model,
    get_detector_model,
    get_pose_model,
    list_pose_models,
)
from pipeline.pose.layouts import COCO_17
from pipeline.pose.topdown import TopDownPoseEstimator
from pipeline.synthetic import pose_scenes as synthetic
from services.cli.pose_cmd import add_detector, add_pose, parse_size

SIZE = (96, 128)


@pytest.fixture(scope="module")
def onnx_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("onnx")
    args = (COCO_17, SIZE, IMAGENET_MEAN, IMAGENET_STD)
    synthetic.build_heatmap_model(d / "heatmap.onnx", *args)
    synthetic.build_simcc_model(d / "simcc.onnx", *args)
    synthetic.build_detector_model(d / "det.onnx", (320, 320), np.array([[0, 0, 10, 10, 0.9]]))
    return d


def test_nothing_registered_says_how_to_register(models_dir: Path) -> None:
    assert list_pose_models() == []
    with pytest.raises(PoseModelError) as info:
        get_pose_model("rtmpose-m")
    assert (
        "markerflow models add-pose PATH --layout coco-wholebody-133 --name NAME "
        "[--input-size 288x384] [--output heatmap|simcc]"
    ) in str(info.value)
    with pytest.raises(PoseModelError, match="markerflow models add-detector PATH"):
        get_detector_model()


def test_add_heatmap_model_records_card(models_dir: Path, onnx_dir: Path) -> None:
    card = add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "tiny", license="Apache-2.0")
    folder = models_dir / "pose" / "tiny" / "1"
    assert card.directory() == folder and card.model_path() == folder / "model.onnx"
    assert sorted(p.name for p in folder.iterdir()) == ["card.json", "model.onnx"]  # no temp files
    assert card.input_size == SIZE and card.output == "heatmap" and card.simcc_split_ratio is None
    assert card.flip_pairs == COCO_17.flip_pairs and card.mean == IMAGENET_MEAN
    assert card.sha256 == sha256_of(folder / "model.onnx") == sha256_of(onnx_dir / "heatmap.onnx")
    assert json.loads((folder / "card.json").read_text())["layout"] == "coco-17"
    assert get_pose_model("tiny") == card and get_pose_model() == card
    assert list_pose_models() == [card]


def test_add_simcc_model_infers_split_ratio(models_dir: Path, onnx_dir: Path) -> None:
    card = add_pose_model(onnx_dir / "simcc.onnx", "COCO_17", "rtm", input_size=SIZE)
    assert card.output == "simcc" and card.simcc_split_ratio == 2.0 and card.layout == "coco-17"


def test_latest_version_and_force(models_dir: Path, onnx_dir: Path) -> None:
    add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "m", version="2")
    add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "m", version="10")
    assert get_pose_model("m").version == "10" and get_pose_model("m", "2").version == "2"
    with pytest.raises(PoseModelError, match="already registered.*--force"):
        add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "m", version="2")
    add_pose_model(onnx_dir / "simcc.onnx", "coco-17", "m", version="2", force=True)
    assert get_pose_model("m", "2").output == "simcc"
    with pytest.raises(PoseModelError, match=r"no pose model 'x'.*have: \['m'\]"):
        get_pose_model("x")


def test_auto_runs_the_manifests_default_pose_beside_others(
    models_dir: Path, onnx_dir: Path
) -> None:
    # blazepose-full is the manifest's default_pose: a model fetched or added beside it (e.g.
    # blazepose-heavy) leaves `--pose auto` on it; without it, auto asks for a name.
    add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "blazepose-heavy")
    assert get_pose_model().name == "blazepose-heavy"  # the only one
    add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "mine")
    with pytest.raises(PoseModelError, match="several pose models.*name one of"):
        get_pose_model()
    add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "blazepose-full")
    assert get_pose_model().name == "blazepose-full"
    assert get_pose_model("mine").name == "mine"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"output": "simcc"}, "gives heatmap outputs.*use --output heatmap"),
        ({"layout": "halpe-26"}, "has 17 keypoints but layout halpe-26 has 26"),
        ({"input_size": (192, 256)}, "disagrees with the model's input.*--input-size 96x128"),
        ({"name": "../evil"}, "becomes a folder name"),
    ],
)
def test_card_and_onnx_mismatch(
    models_dir: Path, onnx_dir: Path, kwargs: dict[str, object], message: str
) -> None:
    args: dict[str, object] = {"layout": "coco-17", "name": "bad", **kwargs}
    with pytest.raises(PoseModelError, match=message):
        add_pose_model(onnx_dir / "heatmap.onnx", **args)  # type: ignore[arg-type]
    assert not (models_dir / "pose" / "bad").exists()


def test_simcc_declared_as_heatmap_and_unknown_layout(models_dir: Path, onnx_dir: Path) -> None:
    with pytest.raises(PoseModelError, match="use --output simcc"):
        add_pose_model(onnx_dir / "simcc.onnx", "coco-17", "s", output="heatmap")
    with pytest.raises(PoseModelError, match="split ratio 3.0 disagrees"):
        add_pose_model(onnx_dir / "simcc.onnx", "coco-17", "s", simcc_split_ratio=3.0)
    with pytest.raises(UnknownLayoutError):
        add_pose_model(onnx_dir / "simcc.onnx", "mpii-16", "s")
    with pytest.raises(PoseModelError, match="no ONNX file"):
        add_pose_model(onnx_dir / "missing.onnx", "coco-17", "s")
    with pytest.raises(PoseModelError, match="person detector must output"):
        add_detector_model(onnx_dir / "heatmap.onnx", "d")


def test_changed_model_file_is_refused(models_dir: Path, onnx_dir: Path) -> None:
    card = add_pose_model(onnx_dir / "heatmap.onnx", "coco-17", "tamper")
    card.model_path().write_bytes((onnx_dir / "simcc.onnx").read_bytes())
    with pytest.raises(PoseModelError, match="does not match the sha256"):
        TopDownPoseEstimator(card).session()


def test_detector_card(models_dir: Path, onnx_dir: Path) -> None:
    card = add_detector_model(onnx_dir / "det.onnx", "det", score_threshold=0.3)
    assert card.input_size == (320, 320) and card.output == "dets" and card.score_threshold == 0.3
    assert card.directory() == models_dir / "person-detector" / "det" / "1"
    assert get_detector_model() == card


def test_cli_commands(models_dir: Path, onnx_dir: Path) -> None:
    app = typer.Typer()
    app.command("add-pose")(add_pose)
    app.command("add-detector")(add_detector)
    runner = CliRunner()
    ok = runner.invoke(
        app, ["add-pose", str(onnx_dir / "heatmap.onnx"), "--layout", "coco-17", "--name", "c"]
    )
    assert ok.exit_code == 0, ok.output
    assert get_pose_model("c").input_size == SIZE
    bad = runner.invoke(
        app,
        ["add-pose", str(onnx_dir / "heatmap.onnx"), "--layout", "coco-17", "--name", "d",
         "--output", "simcc"],
    )  # fmt: skip
    assert bad.exit_code == 1 and "use --output heatmap" in bad.output
    det = runner.invoke(app, ["add-detector", str(onnx_dir / "det.onnx"), "--name", "p"])
    assert det.exit_code == 0, det.output
    assert parse_size("288x384") == (288, 384)
    with pytest.raises(PoseModelError, match="WIDTHxHEIGHT"):
        parse_size("288")
    assert ADD_POSE_HINT.startswith("register one with: markerflow models add-pose")
