"""The three architectures of Falisse et al. (II-B), in PyTorch: ``(B, T, F) -> (B, T, 3R)``.

Linear: one affine map per frame. LSTM: stacked unidirectional LSTM (128 units; 4 layers for
the body, 5 for the arm), then a linear read-out. Transformer: a linear embedding plus a
sinusoidal positional embedding, an encoder stack (2 layers, 4 heads, d_model 256, FF 1024),
and a linear read-out; sinusoidal rather than learned positions so that the exported model
takes any sequence length, as the runtime feeds whole trials (``[1, T, F]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import torch
from torch import nn

ARCHITECTURES: Final[tuple[str, ...]] = ("linear", "lstm", "transformer")


@dataclass(frozen=True)
class ModelConfig:
    arch: str = "lstm"
    #: LSTM: units and layers (None: 4 for the body, 5 for the arm, as in the paper).
    hidden: int = 128
    layers: int | None = None
    #: Transformer.
    d_model: int = 256
    heads: int = 4
    ff: int = 1024
    encoder_layers: int = 2
    dropout: float = 0.1

    def lstm_layers(self, part: str) -> int:
        return self.layers if self.layers is not None else (5 if part == "arm" else 4)


class LinearEnhancer(nn.Module):
    def __init__(self, n_in: int, n_out: int) -> None:
        super().__init__()
        self.out = nn.Linear(n_in, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(x)


class LSTMEnhancer(nn.Module):
    def __init__(self, n_in: int, n_out: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.lstm = nn.LSTM(n_in, hidden, num_layers=layers, batch_first=True)
        self.out = nn.Linear(hidden, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.lstm(x)[0])


class SinusoidalPosition(nn.Module):
    """Adds the Vaswani et al. positional encoding for positions 0..T-1, any T."""

    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.register_buffer(
            "freq", torch.exp(torch.arange(0, d_model, 2) * (-math.log(10000.0) / d_model))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pos = torch.arange(x.shape[1], device=x.device, dtype=x.dtype)[:, None] * self.freq
        enc = torch.stack([pos.sin(), pos.cos()], dim=-1).flatten(-2)
        return x + enc[None, :, : x.shape[-1]]


class EncoderLayer(nn.Module):
    """Post-norm encoder layer (as nn.TransformerEncoderLayer, same parameter count), written
    out so that the TorchScript ONNX exporter keeps the time axis dynamic: PyTorch's fused
    multi-head attention bakes the traced sequence length into a Reshape."""

    def __init__(self, d_model: int, heads: int, ff: int, dropout: float) -> None:
        super().__init__()
        if d_model % heads:
            raise ValueError(f"d_model {d_model} is not divisible by {heads} heads")
        self.heads = heads
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)
        self.ff = nn.Sequential(
            nn.Linear(d_model, ff), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff, d_model)
        )
        self.norm1, self.norm2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.drop1, self.drop2 = nn.Dropout(dropout), nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = x.shape[-1]
        dh = d // self.heads
        qkv = self.qkv(x).unflatten(-1, (3, self.heads, dh))  # (B, T, 3, H, dh)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # (B, H, T, dh)
        att = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(dh), dim=-1)
        y = (att @ v).transpose(1, 2).flatten(-2)  # (B, T, D)
        x = self.norm1(x + self.drop1(self.proj(y)))
        return self.norm2(x + self.drop2(self.ff(x)))


class TransformerEnhancer(nn.Module):
    def __init__(self, n_in: int, n_out: int, cfg: ModelConfig) -> None:
        super().__init__()
        self.embed = nn.Linear(n_in, cfg.d_model)
        self.position = SinusoidalPosition(cfg.d_model)
        self.encoder = nn.Sequential(
            *[
                EncoderLayer(cfg.d_model, cfg.heads, cfg.ff, cfg.dropout)
                for _ in range(cfg.encoder_layers)
            ]
        )
        self.out = nn.Linear(cfg.d_model, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.encoder(self.position(self.embed(x))))


def build_model(cfg: ModelConfig, part: str, n_in: int, n_out: int) -> nn.Module:
    if cfg.arch == "linear":
        return LinearEnhancer(n_in, n_out)
    if cfg.arch == "lstm":
        return LSTMEnhancer(n_in, n_out, cfg.hidden, cfg.lstm_layers(part))
    if cfg.arch == "transformer":
        return TransformerEnhancer(n_in, n_out, cfg)
    raise ValueError(f"unknown architecture {cfg.arch!r}; choose one of {ARCHITECTURES}")


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def warmup_lr(step: int, d_model: int, warmup_steps: int, scale: float = 1.0) -> float:
    """Vaswani et al.'s schedule: linear warm-up, then inverse square root decay."""
    step = max(step, 1)
    return scale * d_model**-0.5 * min(step**-0.5, step * warmup_steps**-1.5)
