"""Training one sub-model (body or arm): Adam, batch 64, foot-weighted MSE, early stopping.

An epoch is one pass over every (window, rotation) pair of the training split, reshuffled, or
``steps_per_epoch`` batches when set (so a short run still validates often). Fresh noise,
swaps and dropouts every time a window is drawn; the validation set is augmented once, with a
fixed seed, so its loss is comparable across epochs. Early stopping on the validation loss
(delta 0, patience 3); the learning rate halves when an epoch does not improve (constant LR
for the transformer's warm-up schedule). The best checkpoint, ``log.json`` and ``curves.png``
are written to the output folder.
"""

from __future__ import annotations

import copy
import json
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from pipeline.markers import DEFAULT_FEATURES
from training.augment import AugmentConfig, Part, fit_standardizer, make_batch, part_for
from training.networks import ModelConfig, build_model, n_parameters, warmup_lr
from training.windows import WindowSet, load_split

log = logging.getLogger(__name__)
Progress = Callable[[dict], None]


@dataclass(frozen=True)
class TrainConfig:
    part: str = "body"
    #: The body's input keypoints (pipeline.markers.FEATURE_SETS); the arm ignores it.
    features: str = DEFAULT_FEATURES
    model: ModelConfig = field(default_factory=ModelConfig)
    #: The paper's LSTM rate; short runs want more (see training.presets).
    lr: float = 6e-5
    #: "plateau": halve on a non-improving epoch; "warmup": Vaswani et al. (scaled by lr/1e-3).
    schedule: str = "plateau"
    warmup_steps: int = 4000
    batch_size: int = 64
    max_epochs: int = 100
    patience: int = 3
    steps_per_epoch: int | None = None
    max_minutes: float | None = None
    foot_weight: float = 2.0
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    val_windows: int | None = 2048
    standardize_windows: int = 2048
    grad_clip: float | None = 1.0
    seed: int = 0
    threads: int = 1
    device: str = "auto"


@dataclass
class TrainResult:
    model: torch.nn.Module
    part: Part
    mean: np.ndarray
    std: np.ndarray
    history: list[dict]
    best_epoch: int
    best_val_loss: float
    best_val_rmse_mm: float
    seconds: float
    n_parameters: int
    stopped: str
    config: TrainConfig

    def summary(self) -> dict:
        return {
            "part": self.part.name,
            "best_epoch": self.best_epoch,
            "best_val_loss": self.best_val_loss,
            "best_val_rmse_mm": self.best_val_rmse_mm,
            "epochs": len(self.history),
            "seconds": self.seconds,
            "n_parameters": self.n_parameters,
            "stopped": self.stopped,
            "config": asdict(self.config),
        }


def device_for(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _fixed_batches(
    ws: WindowSet, part: Part, cfg: TrainConfig, seed: int, limit: int | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Augment ``limit`` windows once (rotation ``i % 8``): x, y and heights."""
    rng = np.random.default_rng(seed)
    ids = np.arange(ws.n_windows)
    if limit is not None and ids.size > limit:
        ids = np.sort(rng.choice(ids, limit, replace=False))
    xs, ys, hs = [], [], []
    for chunk in np.array_split(ids, max(ids.size // 256, 1)):
        kp, mk, h, m = ws.windows(chunk)
        rot = chunk % cfg.augment.rotations
        b = make_batch(kp, mk, h, m, chunk, rot, part, cfg.augment, rng, seed=cfg.seed + 1)
        xs.append(b.x)
        ys.append(b.y)
        hs.append(h)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(hs)


def _pairs(n_windows: int, n_rot: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Endless shuffled (window, rotation) pairs, one full permutation after another."""
    while True:
        perm = rng.permutation(n_windows * n_rot)
        yield from np.stack([perm // n_rot, perm % n_rot], axis=1)


def _evaluate(
    model: torch.nn.Module, x: torch.Tensor, y: torch.Tensor, h: np.ndarray, w: torch.Tensor
) -> tuple[float, float]:
    """Weighted loss and RMSE (mm, per coordinate, de-normalized by height)."""
    model.eval()
    losses, sq = [], []
    with torch.no_grad():
        for a in range(0, x.shape[0], 256):
            pred = model(x[a : a + 256])
            err = pred - y[a : a + 256]
            losses.append(float((w * err**2).mean()) * err.shape[0])
            scale = torch.as_tensor(h[a : a + 256], device=err.device, dtype=err.dtype)
            sq.append(float(((err * scale[:, None, None]) ** 2).mean()) * err.shape[0])
    model.train()
    n = x.shape[0]
    return sum(losses) / n, 1e3 * float(np.sqrt(sum(sq) / n))


def train(
    cfg: TrainConfig, data_dir: Path | str, out_dir: Path | str, progress: Progress | None = None
) -> TrainResult:
    """Train ``cfg.part`` on the shards in ``data_dir``; write checkpoint, log and plot."""
    start = time.perf_counter()
    part = part_for(cfg.part, cfg.features)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    device = device_for(cfg.device)
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 0x7A1]))
    train_ws = load_split(data_dir, "train")
    val_ws = load_split(data_dir, "val")
    sx, _, _ = _fixed_batches(train_ws, part, cfg, cfg.seed + 7, cfg.standardize_windows)
    mean, std = fit_standardizer(sx)
    vx, vy, vh = _fixed_batches(val_ws, part, cfg, cfg.seed + 11, cfg.val_windows)
    as_t = lambda a: torch.as_tensor(a, dtype=torch.float32, device=device)  # noqa: E731
    mean_t, std_t = as_t(mean), as_t(std)
    vx_t, vy_t = (as_t(vx) - mean_t) / std_t, as_t(vy)
    weights = as_t(part.output_weights(cfg.foot_weight))
    model = build_model(cfg.model, part.name, part.n_inputs, part.n_outputs).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    pairs = _pairs(train_ws.n_windows, cfg.augment.rotations, rng)
    full_epoch = -(-train_ws.n_windows * cfg.augment.rotations // cfg.batch_size)
    steps = cfg.steps_per_epoch or full_epoch
    best = (np.inf, np.inf, 0)
    best_state = copy.deepcopy(model.state_dict())
    history: list[dict] = []
    bad_epochs, step, lr, stopped = 0, 0, cfg.lr, "max_epochs"
    deadline = start + 60.0 * cfg.max_minutes if cfg.max_minutes else None
    for epoch in range(1, cfg.max_epochs + 1):
        t_epoch, run_loss, n_done = time.perf_counter(), 0.0, 0
        for _ in range(steps):
            pick = np.stack([next(pairs) for _ in range(cfg.batch_size)])
            kp, mk, h, m = train_ws.windows(pick[:, 0])
            b = make_batch(kp, mk, h, m, pick[:, 0], pick[:, 1], part, cfg.augment, rng, cfg.seed)
            x, y = (as_t(b.x) - mean_t) / std_t, as_t(b.y)
            step += 1
            if cfg.schedule == "warmup":
                lr = warmup_lr(step, cfg.model.d_model, cfg.warmup_steps, cfg.lr / 1e-3)
                for g in opt.param_groups:
                    g["lr"] = lr
            loss = (weights * (model(x) - y) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip:
                torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            run_loss += float(loss.detach())
            n_done += 1
            if deadline and time.perf_counter() > deadline:
                break
        val_loss, val_rmse = _evaluate(model, vx_t, vy_t, vh, weights)
        row = {
            "epoch": epoch,
            "step": step,
            "train_loss": run_loss / max(n_done, 1),
            "val_loss": val_loss,
            "val_rmse_mm": val_rmse,
            "lr": lr,
            "seconds": time.perf_counter() - t_epoch,
        }
        history.append(row)
        if progress:
            progress({**row, "part": part.name})
        log.info("%s epoch %d: %s", part.name, epoch, row)
        if val_loss < best[0]:
            best, bad_epochs = (val_loss, val_rmse, epoch), 0
            best_state = copy.deepcopy(model.state_dict())
            _save_checkpoint(out / "best.pt", model, cfg, part, mean, std, row)
        else:
            bad_epochs += 1
            if cfg.schedule == "plateau":
                lr *= 0.5
                for g in opt.param_groups:
                    g["lr"] = lr
        if bad_epochs >= cfg.patience:
            stopped = "early_stopping"
            break
        if deadline and time.perf_counter() > deadline:
            stopped = "time_budget"
            break
    model.load_state_dict(best_state)
    model.eval()
    result = TrainResult(
        model.cpu(),
        part,
        mean,
        std,
        history,
        best[2],
        float(best[0]),
        float(best[1]),
        time.perf_counter() - start,
        n_parameters(model),
        stopped,
        cfg,
    )
    _write_json(out / "log.json", {**result.summary(), "history": history})
    plot_curves(history, out / "curves.png", title=f"{part.name} ({cfg.model.arch})")
    return result


def _save_checkpoint(
    path: Path,
    model: torch.nn.Module,
    cfg: TrainConfig,
    part: Part,
    mean: np.ndarray,
    std: np.ndarray,
    row: dict,
) -> None:
    tmp = path.with_name(path.name + ".part")
    torch.save(
        {
            "state_dict": model.state_dict(),
            "config": asdict(cfg),
            "part": part.name,
            "mean": mean,
            "std": std,
            "metrics": row,
        },
        tmp,
    )
    tmp.replace(path)


def load_checkpoint(path: Path | str) -> tuple[torch.nn.Module, np.ndarray, np.ndarray, dict]:
    """A best.pt -> (model on CPU, eval mode), mean, std, and its stored config."""
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    cfg = ckpt["config"]
    part = part_for(ckpt["part"], cfg.get("features", DEFAULT_FEATURES))
    model = build_model(ModelConfig(**cfg["model"]), part.name, part.n_inputs, part.n_outputs)
    model.load_state_dict(ckpt["state_dict"])
    return model.eval(), ckpt["mean"], ckpt["std"], cfg


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(data, indent=1, default=str))
    tmp.replace(path)


def plot_curves(history: list[dict], path: Path, title: str = "") -> Path:
    """Train and validation loss per epoch (log scale) and validation RMSE, as a PNG."""
    w, h, pad = 960, 540, 70
    img = np.full((h, w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, title, (pad, 30), font, 0.7, (0, 0, 0), 2, cv2.LINE_AA)
    if not history:
        cv2.imwrite(str(path), img)
        return path
    epochs = np.array([r["epoch"] for r in history], float)
    series = {
        "train loss": (np.array([r["train_loss"] for r in history]), (200, 120, 30)),
        "val loss": (np.array([r["val_loss"] for r in history]), (30, 30, 220)),
    }
    logs = np.log10(np.concatenate([v for v, _ in series.values()]).clip(1e-12))
    lo, hi = float(logs.min()), float(logs.max()) + 1e-9
    x0, x1, y0, y1 = pad, w - pad, h - pad, pad + 20
    cv2.rectangle(img, (x0, y1), (x1, y0), (0, 0, 0), 1)

    def px(e: float, v: float) -> tuple[int, int]:
        fx = (e - epochs[0]) / max(epochs[-1] - epochs[0], 1.0)
        fy = (np.log10(max(v, 1e-12)) - lo) / (hi - lo)
        return int(x0 + fx * (x1 - x0)), int(y0 - fy * (y0 - y1))

    for k, (name, (values, color)) in enumerate(series.items()):
        pts = [px(e, v) for e, v in zip(epochs, values, strict=True)]
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            cv2.line(img, a, b, color, 2, cv2.LINE_AA)
        for p in pts:
            cv2.circle(img, p, 3, color, -1)
        cv2.putText(img, name, (x1 - 170, y1 + 25 + 22 * k), font, 0.55, color, 1, cv2.LINE_AA)
    for frac in (0.0, 0.5, 1.0):
        v = lo + frac * (hi - lo)
        y = int(y0 - frac * (y0 - y1))
        cv2.putText(img, f"{10**v:.2e}", (5, y + 5), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, f"epoch 1..{int(epochs[-1])}", (x0, h - 25), font, 0.5, (0, 0, 0), 1)
    best = min(history, key=lambda r: r["val_loss"])
    note = f"best epoch {best['epoch']}: val RMSE {best['val_rmse_mm']:.1f} mm"
    cv2.putText(img, note, (x0 + 250, h - 25), font, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)
    return path
