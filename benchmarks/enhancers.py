"""`markerflow bench enhancers`: every registered enhancer side by side.

Two measures per enhancer. Test-set RMSE (mm, per coordinate; body and arm): the ``small``
preset's test split (its two held-out base subjects; library + procedural motion) with the
same fixed rotations and 18 mm noise for all. Kinematics: the benchmarks.accuracy protocol for
its "enhanced" condition (same motions, seeds from BENCH_SEED, static trial for scaling, 18 mm
noise, OpenSim scaling + IK on the enhanced markers merged with the keypoints), every enhancer
on the very same synthetic trials, summarized in- and out-of-distribution and overall.
Unregistered model folders can be added as candidates (used right after training).
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.accuracy import BENCH_SEED, AccuracyConfig
from models.registry import load_registry
from pipeline.enhancer import EnhancerConfig, enhance, load_enhancer
from pipeline.errors import PipelineError
from pipeline.kinematics import run_ik, scale_model
from pipeline.metrics import kinematic_error
from pipeline.motions import MOTIONS
from pipeline.synthetic import SyntheticTrial, synthesize_trial
from pipeline.trajectories import MarkerTrajectories

REFERENCE = "opencap-v0.3"
GROUPS = ("in_distribution", "out_of_distribution", "overall")
Progress = Callable[[str], None]


@dataclass(frozen=True)
class EnhancersBenchConfig:
    quick: bool = False
    #: Registered enhancers to compare; () = every enhancer in the registry.
    enhancers: tuple[str, ...] = ()
    #: Unregistered (name, model folder) pairs to include.
    candidates: tuple[tuple[str, str], ...] = ()
    noise_mm: float = 18.0
    seed: int = BENCH_SEED
    quick_duration_s: float = 2.0
    motions: tuple[str, ...] = ()
    #: Test windows scored (None: all; --quick: 256).
    test_windows: int | None = None
    kinematics: bool = True


def _enhancers(config: EnhancersBenchConfig) -> dict[str, object]:
    from training.evaluate import local_enhancer

    names = config.enhancers or tuple(m.name for m in load_registry().of_kind("enhancer"))
    out: dict[str, object] = {n: load_enhancer(n) for n in names}
    for name, folder in config.candidates:
        out[name] = local_enhancer(folder, name, "candidate")
    return out


def _enhanced(
    name: str, enhancer: object, trial: SyntheticTrial, registered: bool
) -> MarkerTrajectories:
    from training.evaluate import enhance_with

    s = trial.subject
    if registered:
        markers = enhance(
            trial.keypoints, s.height_m, s.mass_kg, EnhancerConfig(model=name)
        ).markers
    else:
        markers = enhance_with(enhancer, trial.keypoints, s.height_m, s.mass_kg)  # type: ignore[arg-type]
    return markers.merged(trial.keypoints)


def kinematics(
    config: EnhancersBenchConfig,
    enhancers: dict[str, object],
    workdir: Path,
    progress: Progress | None = None,
) -> dict[str, dict]:
    """Per enhancer, per motion: rot mean/max (deg), trans mean (mm), seconds."""
    acc = AccuracyConfig(
        quick=config.quick,
        noise_mm=config.noise_mm,
        seed=config.seed,
        quick_duration_s=config.quick_duration_s,
        motions=config.motions,
    )
    registered = {m.name for m in load_registry().of_kind("enhancer")}
    rows: dict[str, dict] = {n: {} for n in enhancers}
    for i, motion in enumerate(acc.motion_names()):
        if progress:
            progress(motion)
        seed = acc.seed + i  # exactly benchmarks.accuracy.run_motion's trials
        duration = acc.quick_duration_s if acc.quick else None
        static = synthesize_trial("static", seed, noise_mm=acc.noise_mm)
        trial = synthesize_trial(motion, seed, noise_mm=acc.noise_mm, duration_s=duration)
        s = trial.subject
        for name, enh in enhancers.items():
            t0 = time.perf_counter()
            cdir = workdir / name / motion
            try:
                static_in = _enhanced(name, enh, static, name in registered)
                trial_in = _enhanced(name, enh, trial, name in registered)
                scaled = scale_model(static_in, s.height_m, s.mass_kg, cdir, markerset="lstm")
                ik = run_ik(scaled.model_path, trial_in, cdir, markerset="lstm", name=motion)
            except PipelineError as exc:  # a bad enhancer fails scaling: record, go on
                rows[name][motion] = {"error": str(exc), "seconds": time.perf_counter() - t0}
                continue
            err = kinematic_error(trial.coordinates, ik.coordinates)
            rows[name][motion] = {**err.summary(), "seconds": time.perf_counter() - t0}
    return rows


def summarize(per_motion: dict[str, dict]) -> dict[str, dict[str, float]]:
    names = tuple(per_motion)
    groups = {
        "in_distribution": [n for n in names if MOTIONS[n].in_distribution],
        "out_of_distribution": [n for n in names if not MOTIONS[n].in_distribution],
        "overall": list(names),
    }
    out = {}
    for group, members in groups.items():
        if not members:
            continue
        rows = [per_motion[n] for n in members if "error" not in per_motion[n]]
        failed = len(members) - len(rows)
        if not rows:
            out[group] = {
                "rot_mean_deg": float("nan"),
                "rot_max_deg": float("nan"),
                "trans_mean_mm": float("nan"),
                "failed": failed,
            }
            continue
        out[group] = {
            "failed": failed,
            "rot_mean_deg": float(np.mean([r["rot_mean_deg"] for r in rows])),
            "rot_max_deg": float(np.max([r["rot_max_deg"] for r in rows])),
            "trans_mean_mm": float(np.mean([r["trans_mean_mm"] for r in rows])),
        }
    return out


def run(
    config: EnhancersBenchConfig, workdir: Path | None = None, progress: Progress | None = None
) -> dict:
    """The JSON-ready result: ``{"enhancers": {name: {...}}, "reference": ..., ...}``."""
    from training.dataset import synthesize_split
    from training.evaluate import heldout_rmse_mm
    from training.presets import get_preset

    t0 = time.perf_counter()
    enhancers = _enhancers(config)
    if progress:
        progress("test set")
    limit = (
        config.test_windows if config.test_windows is not None else (256 if config.quick else None)
    )
    ws = synthesize_split(get_preset("small").data, "test")
    if limit is not None and ws.n_windows > limit:
        keep = np.sort(np.random.default_rng(0).choice(ws.n_windows, limit, replace=False))
        ws = type(ws)(
            ws.keypoints,
            ws.markers,
            ws.height_m,
            ws.mass_kg,
            ws.starts[keep],
            ws.window_frames,
            tuple(ws.sources[i] for i in keep),
        )
    result: dict = {"enhancers": {}, "reference": REFERENCE}
    for name, enh in enhancers.items():
        result["enhancers"][name] = {"test_rmse_mm": heldout_rmse_mm(enh, ws, config.noise_mm)}  # type: ignore[arg-type]
    if config.kinematics:
        with tempfile.TemporaryDirectory(prefix="markerflow-enh-") as tmp:
            rows = kinematics(config, enhancers, Path(workdir) if workdir else Path(tmp), progress)
        for name, per_motion in rows.items():
            result["enhancers"][name]["kinematics"] = summarize(per_motion)
            result["enhancers"][name]["motions"] = per_motion
    result["config"] = {
        "quick": config.quick,
        "noise_mm": config.noise_mm,
        "seed": config.seed,
        "test_windows": int(ws.n_windows),
        "test_set": "preset small, split test",
        "seconds": time.perf_counter() - t0,
    }
    return result


def markdown_table(result: dict) -> str:
    head = "| enhancer | test RMSE body / arm (mm) |"
    groups = [
        g for g in GROUPS if any(g in e.get("kinematics", {}) for e in result["enhancers"].values())
    ]
    labels = {"in_distribution": "in-dist", "out_of_distribution": "OOD", "overall": "overall"}
    for g in groups:
        head += f" {labels[g]} rot mean / max (°) | {labels[g]} trans (mm) |"
    lines = [head, "|" + "---|" * (2 + 2 * len(groups))]
    for name, e in result["enhancers"].items():
        mark = " (reference)" if name == result["reference"] else ""
        rmse = e["test_rmse_mm"]
        row = f"| {name}{mark} | {rmse['body']:.1f} / {rmse['arm']:.1f} |"
        for g in groups:
            k = e.get("kinematics", {}).get(g)
            if not k:
                row += " – | – |"
                continue
            failed = f" ({k['failed']} failed)" if k.get("failed") else ""
            row += (
                f" {k['rot_mean_deg']:.2f} / {k['rot_max_deg']:.2f}{failed} "
                f"| {k['trans_mean_mm']:.1f} |"
            )
        lines.append(row)
    return "\n".join(lines)


def write_json(result: dict, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(path)
    return path
