"""Architectures: shapes, paper-sized parameter counts, warm-up schedule, a tiny training run."""

from pathlib import Path

import pytest
import torch

from training.augment import PARTS
from training.networks import ModelConfig, build_model, n_parameters, warmup_lr
from training.train import TrainConfig, load_checkpoint, train

torch.set_num_threads(1)


@pytest.mark.parametrize("arch", ["linear", "lstm", "transformer"])
@pytest.mark.parametrize("part", ["body", "arm"])
def test_forward_shapes(arch: str, part: str) -> None:
    p = PARTS[part]
    cfg = ModelConfig(arch=arch, hidden=16, layers=2, d_model=32, heads=4, ff=64)
    model = build_model(cfg, part, p.n_inputs, p.n_outputs).eval()
    for t in (1, 60, 97):
        assert model(torch.zeros(3, t, p.n_inputs)).shape == (3, t, p.n_outputs)


def test_paper_sizes() -> None:
    body, arm = PARTS["body"], PARTS["arm"]
    lstm_body = build_model(ModelConfig(), "body", body.n_inputs, body.n_outputs)
    lstm_arm = build_model(ModelConfig(), "arm", arm.n_inputs, arm.n_outputs)
    assert lstm_body.lstm.num_layers == 4 and lstm_arm.lstm.num_layers == 5
    # Keras counts one bias per gate, PyTorch two: ours is ~0.4% above the paper's 498,409
    assert abs(n_parameters(lstm_body) - 498_409) / 498_409 < 0.01
    tf = ModelConfig(arch="transformer")
    assert n_parameters(build_model(tf, "body", body.n_inputs, body.n_outputs)) == 1_618_793
    assert n_parameters(build_model(tf, "arm", arm.n_inputs, arm.n_outputs)) == 1_591_832
    assert n_parameters(build_model(ModelConfig(arch="linear"), "body", 47, 105)) == 5_040
    assert n_parameters(build_model(ModelConfig(arch="linear"), "arm", 23, 24)) == 576


def test_warmup_schedule() -> None:
    lrs = [warmup_lr(s, 256, 100) for s in (1, 50, 100, 400)]
    assert lrs[0] < lrs[1] < lrs[2] and lrs[3] == pytest.approx(lrs[2] / 2)


def test_tiny_training_lowers_the_loss(tiny_data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(
        part="body",
        model=ModelConfig(arch="lstm", hidden=32, layers=1),
        lr=3e-3,
        max_epochs=4,
        steps_per_epoch=8,
        batch_size=16,
        val_windows=32,
        standardize_windows=32,
    )
    result = train(cfg, tiny_data, tmp_path)
    losses = [r["val_loss"] for r in result.history]
    assert len(losses) >= 2 and min(losses[1:]) < losses[0]
    assert result.best_val_loss == min(losses)
    assert (tmp_path / "best.pt").is_file() and (tmp_path / "curves.png").stat().st_size > 1000
    assert (tmp_path / "log.json").is_file()
    model, mean, std, stored = load_checkpoint(tmp_path / "best.pt")
    assert mean.shape == std.shape == (47,) and stored["part"] == "body"
    x = torch.zeros(1, 60, 47)
    torch.testing.assert_close(model(x), result.model(x))


def test_early_stopping(tiny_data: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(
        part="arm",
        model=ModelConfig(arch="linear"),
        lr=1e-9,
        max_epochs=20,
        patience=3,
        steps_per_epoch=2,
        batch_size=8,
        val_windows=16,
        standardize_windows=16,
    )
    result = train(cfg, tiny_data, tmp_path)
    assert result.stopped == "early_stopping" and len(result.history) < 20
