"""Scoring enhancers on held-out windows: test-set RMSE through the runtime's own sub-models.

Every enhancer, ours or OpenCap's, is run through pipeline.enhancement.enhancer.SubModel.run
(the exact runtime normalization) on the same windows, with the same fixed augmentation: rotation
``i % 8`` of window ``i`` and 18 mm keypoint noise, no swaps or dropouts.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnxruntime as ort

from pipeline.enhancement.enhancer import Enhancer, sub_model
from pipeline.markers import ANATOMICAL_MARKERS, DEFAULT_FEATURES, ROOT_PAIR, indices
from pipeline.onnx_providers import providers
from pipeline.trajectories import MarkerTrajectories
from training.augment import AugmentConfig, add_noise, rotate, rotation_matrices
from training.windows import WindowSet


def folder_features(model_dir: Path | str) -> str:
    """A model folder's feature set: its card.json ``features``, else v0.3's (older cards)."""
    card = Path(model_dir) / "card.json"
    if not card.is_file():
        return DEFAULT_FEATURES
    return json.loads(card.read_text()).get("features", DEFAULT_FEATURES)


def local_enhancer(
    model_dir: Path | str,
    name: str,
    version: str,
    threads: int = 1,
    features: str | None = None,
) -> Enhancer:
    """An enhancer from a model folder (``body/``, ``arm/``, card.json) not registered yet;
    ``features``: its body feature set (default: the card's)."""
    d = Path(model_dir)
    features = features or folder_features(d)
    subs = {}
    for part_name in ("body", "arm"):
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        session = ort.InferenceSession(
            str(d / part_name / "model.onnx"), sess_options=opts, providers=providers()
        )
        subs[part_name] = sub_model(
            name,
            features,
            part_name,
            session,
            d / part_name / "mean.npy",
            d / part_name / "std.npy",
        )
    return Enhancer(name, version, subs["body"], subs["arm"], features)


def enhance_with(
    enhancer: Enhancer, keypoints: MarkerTrajectories, height_m: float, mass_kg: float
) -> MarkerTrajectories:
    """pipeline.enhancement.enhancer.enhance for gap-free keypoints, with an enhancer object in
    hand."""
    pos = keypoints.positions
    if not np.isfinite(pos).all():
        raise ValueError(
            "enhance_with needs finite keypoints; use pipeline.enhancement.enhancer.enhance"
        )
    root = pos[:, [keypoints.names.index(n) for n in ROOT_PAIR]].mean(axis=1, keepdims=True)
    out = []
    for sub in (enhancer.body, enhancer.arm):
        idx = [keypoints.names.index(n) for n in sub.features]
        out.append(sub.run(pos[:, idx], root, height_m, mass_kg))
    return MarkerTrajectories(
        ANATOMICAL_MARKERS, np.concatenate(out, axis=1), keypoints.rate_hz, keypoints.times
    )


def heldout_rmse_mm(
    enhancer: Enhancer, ws: WindowSet, noise_mm: float = 18.0, seed: int = 0
) -> dict[str, float]:
    """Per-coordinate RMSE (mm) of each sub-model's markers over every window of ``ws``."""
    cfg = replace(AugmentConfig(), noise_mm=noise_mm, dropout_prob=0.0, swap_prob=0.0)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E57]))
    sq = {"body": 0.0, "arm": 0.0}
    count = {"body": 0, "arm": 0}
    hips = indices(ROOT_PAIR)
    for start in range(0, ws.n_windows, 64):
        ids = np.arange(start, min(start + 64, ws.n_windows))
        kp, mk, h, m = ws.windows(ids)
        r = rotation_matrices(ids, ids % cfg.rotations, seed + 1)
        kp, mk = add_noise(rotate(kp, r), cfg.noise_mm, rng), rotate(mk, r)
        for b in range(ids.size):
            root = kp[b][:, hips].mean(axis=1, keepdims=True)
            for name, sub in (("body", enhancer.body), ("arm", enhancer.arm)):
                pred = sub.run(kp[b][:, indices(sub.features)], root, float(h[b]), float(m[b]))
                true = mk[b][:, indices(sub.responses, ANATOMICAL_MARKERS)]
                sq[name] += float(((pred - true) ** 2).sum())
                count[name] += true.size
    return {k: 1e3 * float(np.sqrt(sq[k] / max(count[k], 1))) for k in sq}
