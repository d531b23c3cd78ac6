"""ONNX export: equal to PyTorch with a dynamic time axis; runs through
pipeline.enhancement.enhancer."""

from pathlib import Path

import numpy as np
import pytest
import torch

import pipeline.enhancement.enhancer as enhancer_module
from models.registry import parse_manifest
from pipeline.enhancement.enhancer import enhance
from pipeline.markers import ANATOMICAL_MARKERS
from pipeline.stage_configs import EnhancerConfig
from pipeline.synthetic.trials import synthesize_trial
from training.augment import PARTS
from training.card import build_card
from training.evaluate import enhance_with, heldout_rmse_mm, local_enhancer
from training.export import check_onnx, export_onnx, manifest_block, write_part
from training.networks import ModelConfig, build_model

torch.set_num_threads(1)
TINY = {
    "linear": ModelConfig(arch="linear"),
    "lstm": ModelConfig(arch="lstm", hidden=16, layers=2),
    "transformer": ModelConfig(arch="transformer", d_model=32, heads=4, ff=64, encoder_layers=1),
}


@pytest.mark.parametrize("arch", sorted(TINY))
def test_onnx_equals_pytorch_for_two_lengths(arch: str, tmp_path: Path) -> None:
    p = PARTS["body"]
    model = build_model(TINY[arch], "body", p.n_inputs, p.n_outputs).eval()
    path = export_onnx(model, p.n_inputs, tmp_path / "m.onnx")
    assert check_onnx(model, path, p.n_inputs, p.n_outputs, lengths=(60, 131)) < 1e-4


def _tiny_model_dir(root: Path, name: str = "tiny-enhancer", version: str = "0") -> Path:
    d = root / name / version
    torch.manual_seed(0)
    for part, p in PARTS.items():
        model = build_model(TINY["lstm"], part, p.n_inputs, p.n_outputs).eval()
        mean = np.zeros(p.n_inputs)
        mean[-2:] = (1.7, 70.0)
        std = np.full(p.n_inputs, 0.3)
        std[-2:] = (0.1, 10.0)
        write_part(model, part, mean, std, d)
    return d


def test_exported_model_runs_through_the_enhancer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the trial first: it needs the real assets, which the temporary registry below hides
    trial = synthesize_trial("walk", 3, noise_mm=18.0, duration_s=1.0)
    assets = tmp_path / "assets"
    d = _tiny_model_dir(assets)
    block = manifest_block("tiny-enhancer", "0", d, "a test model")
    # a temporary registry: the block, with a dummy source so files live under assets/
    text = (
        'schema = 1\n[sources.tmp]\nkind = "pypi-wheel"\nrequirement = "x==1"\n'
        'wheel = "x.whl"\nsha256 = "0"\n\n' + block.replace('source = "local"', 'source = "tmp"')
    )
    registry = parse_manifest(text)
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(assets))
    monkeypatch.setattr(enhancer_module, "load_registry", lambda: registry)
    assert registry.get("tiny-enhancer").verify() == []
    s = trial.subject
    res = enhance(trial.keypoints, s.height_m, s.mass_kg, EnhancerConfig(model="tiny-enhancer"))
    assert res.markers.names == ANATOMICAL_MARKERS and res.valid.all()
    assert res.markers.positions.shape == (61, 43, 3) and res.model == "tiny-enhancer"
    # the helper the benchmark uses for unregistered folders gives the same markers
    local = enhance_with(local_enhancer(d, "tiny", "0"), trial.keypoints, s.height_m, s.mass_kg)
    np.testing.assert_allclose(local.positions, res.markers.positions, atol=1e-6)


def test_test_rmse_and_card(tiny_data: Path, tmp_path: Path) -> None:
    from training.windows import load_split

    d = _tiny_model_dir(tmp_path)
    ws = load_split(tiny_data, "test", max_windows=4)
    rmse = heldout_rmse_mm(local_enhancer(d, "tiny", "0"), ws)
    assert set(rmse) == {"body", "arm"} and all(v > 0 for v in rmse.values())
    import json

    dataset = json.loads((tiny_data / "dataset.json").read_text())
    card = build_card("tiny", "0", "test", dataset, {}, {"test_rmse_mm": rmse})
    assert card["contract"]["body"]["input"] == "[batch, time, 47]" and card["credits"] == []
    assert card["data"]["hours"] > 0
