"""ONNX export with OpenCap's contract, checked against PyTorch, and the model folder layout.

Contract (what pipeline.enhancement.enhancer feeds and expects): input ``[batch, time, 47]``
(body) or ``[batch, time, 23]`` (arm), float32, standardized; output ``[batch, time, 105]``
/ ``[..., 24]`` in height units relative to the hip midpoint; batch and time axes dynamic.
Beside each
``model.onnx``: ``mean.npy`` and ``std.npy`` (float64, one value per input feature).
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Final

import numpy as np
import onnxruntime as ort
import torch

from models.registry import sha256_of
from pipeline.errors import ModelAssetError
from pipeline.markers import DEFAULT_FEATURES
from training.augment import part_for

OPSET: Final[int] = 17
TOLERANCE: Final[float] = 1e-4
FILES: Final[tuple[str, ...]] = tuple(
    f"{part}/{name}" for part in ("body", "arm") for name in ("model.onnx", "mean.npy", "std.npy")
)


def export_onnx(model: torch.nn.Module, n_inputs: int, path: Path | str) -> Path:
    """Export ``model`` (eval mode, CPU) with dynamic batch and time axes."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = model.cpu().eval()
    example = torch.zeros(1, 60, n_inputs)
    tmp = path.with_name(path.name + ".part")
    with warnings.catch_warnings():
        # the LSTM batch-size warning: h0/c0 are zeros made inside the graph, so any batch runs
        warnings.simplefilter("ignore", UserWarning)
        torch.onnx.export(
            model,
            (example,),
            str(tmp),
            input_names=["input"],
            output_names=["output"],
            dynamic_axes={"input": {0: "batch", 1: "time"}, "output": {0: "batch", 1: "time"}},
            opset_version=OPSET,
            dynamo=False,
        )
    tmp.replace(path)
    return path


def check_onnx(
    model: torch.nn.Module,
    path: Path | str,
    n_inputs: int,
    n_outputs: int,
    lengths: tuple[int, ...] = (60, 157),
    tolerance: float = TOLERANCE,
) -> float:
    """Largest |ONNX - PyTorch| over random inputs of each length (batch 2, and batch 1 as the
    runtime runs it); raises ModelAssetError over ``tolerance`` or on a wrong shape."""
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
    gen = torch.Generator().manual_seed(0)
    worst = 0.0
    for t in lengths:
        for batch in (1, 2):
            x = torch.randn(batch, t, n_inputs, generator=gen)
            with torch.no_grad():
                want = model.cpu().eval()(x).numpy()
            got = session.run(None, {session.get_inputs()[0].name: x.numpy()})[0]
            if got.shape != (batch, t, n_outputs):
                raise ModelAssetError(
                    f"{path}: output {got.shape}, expected {(batch, t, n_outputs)}"
                )
            worst = max(worst, float(np.abs(got - want).max()))
    if worst > tolerance:
        raise ModelAssetError(f"{path}: ONNX differs from PyTorch by {worst:.2e} > {tolerance:g}")
    return worst


def write_part(
    model: torch.nn.Module,
    part: str,
    mean: np.ndarray,
    std: np.ndarray,
    model_dir: Path | str,
    features: str = DEFAULT_FEATURES,
) -> float:
    """``model_dir/<part>/{model.onnx, mean.npy, std.npy}``; returns the ONNX check's max error.
    ``features``: the body's feature set (pipeline.markers.FEATURE_SETS)."""
    p = part_for(part, features)
    if mean.shape != (p.n_inputs,) or std.shape != (p.n_inputs,):
        raise ModelAssetError(f"{part}: mean/std must have {p.n_inputs} values")
    d = Path(model_dir) / part
    onnx_path = export_onnx(model, p.n_inputs, d / "model.onnx")
    err = check_onnx(model, onnx_path, p.n_inputs, p.n_outputs)
    np.save(d / "mean.npy", np.asarray(mean, dtype=np.float64))
    np.save(d / "std.npy", np.asarray(std, dtype=np.float64))
    return err


def manifest_block(
    name: str,
    version: str,
    model_dir: Path | str,
    description: str,
    attribution: str = "",
    features: str = DEFAULT_FEATURES,
) -> str:
    """The ``[[models]]`` TOML entry for models/manifest.toml (source "local")."""
    d = Path(model_dir)
    lines = [
        "[[models]]",
        f'name = "{name}"',
        f'version = "{version}"',
        'kind = "enhancer"',
        'source = "local"',
        'license = "Apache-2.0"',
    ]
    if attribution:
        lines.append(f'attribution = "{attribution}"')
    lines += [f'description = "{description}"', f'features = "{features}"', "files = ["]
    for f in FILES + ("card.json",):
        if (d / f).is_file():
            lines.append(f'  {{ path = "{f}", sha256 = "{sha256_of(d / f)}" }},')
    lines.append("]")
    return "\n".join(lines) + "\n"
