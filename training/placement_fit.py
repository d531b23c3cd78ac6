"""Fit the keypoint placement an enhancer was trained on: ``python -m training.placement_fit``.

OpenCap's v0.3 learned its training data's keypoint placement, which is not ours. Without
paired detector/marker data we can still recover it: find the per-keypoint offsets (in body
frames, left/right mirrored, midline keypoints kept on the midline) that make v0.3, fed our
shifted keypoints, reproduce our true markers best. A small least-squares problem (29
parameters, ridge towards zero) over noise-free synthetic trials of the training seeds (never
the benchmark's); the Jacobian is by finite differences, every perturbation run in one
batched ONNX call. The result, with how it was made, goes to training/placements/.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from pipeline.enhancement.enhancer import Enhancer, SubModel, load_enhancer
from pipeline.markers import KEYPOINTS, ROOT_PAIR, indices
from pipeline.synthetic.seeds import BENCH_SEED
from pipeline.synthetic.subjects import KEYPOINT_MARKERS
from pipeline.synthetic.trials import synthesize_trial
from training.placement import MIDLINE, PLACEMENTS_DIR, Placement, mirrored, trial_rotations

#: The free parameters: (keypoint type, axes). Sided types are the right side's.
_TYPES = tuple(dict.fromkeys(k if k in MIDLINE else k[1:] for k in KEYPOINT_MARKERS))


@dataclass(frozen=True)
class FitConfig:
    enhancer: str = "opencap-v0.3"
    motions: tuple[str, ...] = ("walk", "run", "squat", "sit_to_stand", "drop_jump", "arm_raise")
    seeds: tuple[int, ...] = (900, 901)
    duration_s: float = 2.0
    #: Ridge weight: mm of marker RMSE one mm of offset costs.
    ridge: float = 0.02
    bound_m: float = 0.08
    step_m: float = 0.002


def n_params() -> int:
    return sum(2 if t in MIDLINE else 3 for t in _TYPES)


def offsets_of(p: np.ndarray) -> np.ndarray:
    """``(29,)`` parameters -> ``(19, 3)`` mirrored offsets (metres)."""
    sided, k = {}, 0
    for t in _TYPES:
        n = 2 if t in MIDLINE else 3
        sided[t] = np.concatenate([p[k : k + n], np.zeros(3 - n)])
        k += n
    return mirrored(sided)


@dataclass(frozen=True)
class _Data:
    kp: np.ndarray  # (N, T, 20, 3) clean keypoints
    rot: np.ndarray  # (N, T, 19, 3, 3)
    markers: np.ndarray  # (N, T, 43, 3)
    height: np.ndarray  # (N,)
    mass: np.ndarray
    scale: np.ndarray


def _trials(cfg: FitConfig) -> _Data:
    kps, rots, mks, hs, ms, sc = [], [], [], [], [], []
    for seed in cfg.seeds:
        if seed >= BENCH_SEED:
            raise ValueError("fit seeds must stay below the benchmark's")
        for motion in cfg.motions:
            tr = synthesize_trial(motion, seed, duration_s=cfg.duration_s)
            kps.append(tr.keypoints_clean.positions)
            rots.append(trial_rotations(tr.subject, tr.coordinates))
            mks.append(tr.markers.positions)
            hs.append(tr.subject.height_m)
            ms.append(tr.subject.mass_kg)
            sc.append(tr.subject.scale)
    n = min(k.shape[0] for k in kps)
    return _Data(
        np.stack([k[:n] for k in kps]),
        np.stack([r[:n] for r in rots]),
        np.stack([m[:n] for m in mks]),
        np.array(hs),
        np.array(ms),
        np.array(sc),
    )


def _run_batched(sub: SubModel, kp: np.ndarray, h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """SubModel.run over a batch: kp ``(B, T, 20, 3)`` -> ``(B, T, R, 3)`` metres."""
    root = kp[:, :, indices(ROOT_PAIR)].mean(axis=2, keepdims=True)
    b, t = kp.shape[:2]
    rel = ((kp[:, :, indices(sub.features)] - root) / h[:, None, None, None]).reshape(b, t, -1)
    extra = np.broadcast_to(np.stack([h, m], axis=1)[:, None], (b, t, 2))
    x = (np.concatenate([rel, extra], axis=2) - sub.mean) / sub.std
    y = sub.session.run(None, {sub.session.get_inputs()[0].name: x.astype(np.float32)})[0]
    return y.reshape(b, t, len(sub.responses), 3) * h[:, None, None, None] + root


def _predict(enh: Enhancer, data: _Data, params: np.ndarray) -> np.ndarray:
    """``(P, 29)`` parameter sets -> ``(P, N, T, 43, 3)`` predicted markers."""
    p_n = params.shape[0]
    offs = np.stack([offsets_of(p) for p in params])  # (P, 19, 3)
    scaled = offs[:, None] * data.scale[None, :, None, None]  # (P, N, 19, 3)
    moved = np.einsum("ntkij,pnkj->pntki", data.rot, scaled)
    kp = np.broadcast_to(data.kp, (p_n,) + data.kp.shape).copy()
    idx = [KEYPOINTS.index(k) for k in KEYPOINT_MARKERS]
    kp[:, :, :, idx] += moved
    flat = kp.reshape((-1,) + kp.shape[2:])
    h, m = np.tile(data.height, p_n), np.tile(data.mass, p_n)
    out = np.concatenate([_run_batched(s, flat, h, m) for s in (enh.body, enh.arm)], axis=2)
    return out.reshape((p_n,) + data.markers.shape)


def fit(cfg: FitConfig) -> tuple[np.ndarray, dict]:
    """Best ``(19, 3)`` offsets and a summary (RMSE before/after, iterations)."""
    enh = load_enhancer(cfg.enhancer)
    data = _trials(cfg)
    true = data.markers  # ANATOMICAL_MARKERS = body responses then arm responses
    count = true.size
    w = np.sqrt(cfg.ridge)

    def residuals_of(pred: np.ndarray, params: np.ndarray) -> np.ndarray:
        err = 1e3 * (pred - true).reshape(pred.shape[0], -1) / np.sqrt(count)
        return np.concatenate([err, 1e3 * w * params], axis=1)

    def fun(p: np.ndarray) -> np.ndarray:
        return residuals_of(_predict(enh, data, p[None]), p[None])[0]

    def jac(p: np.ndarray) -> np.ndarray:
        steps = p[None] + cfg.step_m * np.eye(p.size)
        base = fun(p)
        r = residuals_of(_predict(enh, data, steps), steps)
        return ((r - base[None]) / cfg.step_m).T

    p0 = np.zeros(n_params())
    res = least_squares(
        fun, p0, jac=jac, bounds=(-cfg.bound_m, cfg.bound_m), x_scale=0.01, max_nfev=40
    )

    def rmse(p: np.ndarray) -> float:
        return float(1e3 * np.sqrt(np.mean((_predict(enh, data, p[None])[0] - true) ** 2)))

    summary = {
        "marker_rmse_mm_before": rmse(p0),
        "marker_rmse_mm_after": rmse(res.x),
        "iterations": int(res.nfev),
        "status": res.message,
        "frames": int(data.kp.shape[0] * data.kp.shape[1]),
    }
    return offsets_of(res.x), summary


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=PLACEMENTS_DIR / "v03_fitted.json")
    args = ap.parse_args(argv)
    cfg = FitConfig()
    offsets, summary = fit(cfg)
    source = (
        f"fitted by `python -m training.placement_fit`: offsets that make {cfg.enhancer} "
        "reproduce our true markers from our shifted noise-free keypoints (least squares, "
        "mirrored left/right, ridge towards zero) on pipeline.synthetic.trials trials of training "
        "seeds; see 'fit'"
    )
    data = Placement("v03_fitted", offsets, source).to_json()
    data["fit"] = {"config": asdict(cfg), **summary}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".part")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(args.out)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
