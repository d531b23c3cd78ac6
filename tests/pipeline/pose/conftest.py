"""Tiny ONNX pose models (built with onnx.helper) and disk scenes for the pose tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.pose.cards import IMAGENET_MEAN, IMAGENET_STD, PoseModelCard, add_pose_model
from pipeline.pose.layouts import COCO_17
from pipeline.synthetic import pose_scenes as synthetic

INPUT_SIZE = (192, 256)  # (w, h), mmpose's usual top-down input
FRAME_SIZE = (240, 320)  # (w, h)


@pytest.fixture
def models_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "assets"
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(root))
    return root


@pytest.fixture(scope="session")
def onnx_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The tiny models, built once per test session."""
    d = tmp_path_factory.mktemp("onnx")
    args = (COCO_17, INPUT_SIZE, IMAGENET_MEAN, IMAGENET_STD)
    return {
        "heatmap": synthetic.build_heatmap_model(d / "heatmap.onnx", *args),
        "simcc": synthetic.build_simcc_model(d / "simcc.onnx", *args),
        "constant": synthetic.build_heatmap_model(d / "constant.onnx", *args, zero_input=True),
        "heatmap-b1": synthetic.build_heatmap_model(d / "heatmap_b1.onnx", *args, batch=1),
    }


@pytest.fixture
def register(models_dir: Path, onnx_files: dict[str, Path]) -> Callable[..., PoseModelCard]:
    def add(kind: str = "heatmap", **kwargs: object) -> PoseModelCard:
        return add_pose_model(onnx_files[kind], "coco-17", f"tiny-{kind}", **kwargs)  # type: ignore[arg-type]

    return add


@pytest.fixture
def scenes() -> tuple[list[np.ndarray], np.ndarray]:
    """Four frames of one subject filling the frame, and the ``(4, 17, 2)`` true centres."""
    rng = np.random.default_rng(7)
    w, h = FRAME_SIZE
    drawn = [
        synthetic.render_scene(COCO_17, (20, 20, w - 20, h - 20), FRAME_SIZE, rng) for _ in range(4)
    ]
    return [f for f, _ in drawn], np.array([c for _, c in drawn])
