"""`markerflow bench accuracy`: IK on true markers vs enhanced markers vs raw keypoints.

For each library motion: a synthetic subject (seeded), its static trial for scaling, and
the motion with Gaussian keypoint noise. Four inputs to OpenSim scaling + IK:
(a) the true anatomical markers, (b) markers enhanced from the noisy keypoints,
(c) the noisy keypoints themselves with a keypoint marker set, and (d) ``no_static``: the
enhanced markers of (b) with no static trial, scaled on the motion itself as `markerflow
process` does in a session without one (pipeline.opensim.scaling_source). Metrics as in
Falisse et al. Table II. Benchmark seeds start at BENCH_SEED and are held out of enhancer
training.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.enhancement.enhancer import enhance
from pipeline.io.trc import write_trc
from pipeline.metrics import kinematic_error
from pipeline.opensim.ik import run_ik
from pipeline.opensim.scaling import ScalingResult, scale_model
from pipeline.opensim.scaling_source import scale_on_sources, scaling_sources
from pipeline.stage_configs import DEFAULT_ENHANCER, EnhancerConfig
from pipeline.synthetic.motions import MOTIONS
from pipeline.synthetic.seeds import BENCH_SEED
from pipeline.synthetic.trials import SyntheticTrial, synthesize_trial
from pipeline.trajectories import MarkerTrajectories

CONDITIONS = ("true", "enhanced", "keypoints", "no_static")
#: Falisse et al., Table II (accuracy task, video), for reference next to our numbers.
#: Targets for scaling without a static trial, against the same markers scaled on one:
#: mean error within 1 deg, and no DOF more than 5 deg worse (issue 24).
NO_STATIC_MEAN_DEG = 1.0
NO_STATIC_DOF_DEG = 5.0
PAPER_TABLE_II = {
    "LSTM-enhanced markers": {"rot_mean_deg": 4.1, "rot_max_deg": 8.7, "trans_mean_mm": 12.8},
    "raw keypoints": {"rot_mean_deg": 9.6, "rot_max_deg": 43.1, "trans_mean_mm": 24.6},
}

Progress = Callable[[str], None]


@dataclass(frozen=True)
class AccuracyConfig:
    quick: bool = False
    noise_mm: float = 18.0
    seed: int = BENCH_SEED
    #: Clip length in --quick mode; full runs use each motion's default duration.
    quick_duration_s: float = 2.0
    enhancer: str = DEFAULT_ENHANCER
    motions: tuple[str, ...] = ()

    def motion_names(self) -> tuple[str, ...]:
        return self.motions or tuple(n for n in MOTIONS if n != "static")


def _condition_inputs(
    condition: str, trial: SyntheticTrial, config: AccuracyConfig
) -> tuple[MarkerTrajectories, str, float]:
    """The markers fed to scaling/IK for one condition, its marker set, and enhance seconds."""
    if condition == "true":
        return trial.markers.merged(trial.keypoints_clean), "lstm", 0.0
    if condition == "keypoints":
        return trial.keypoints, "body25", 0.0
    t0 = time.perf_counter()
    subject = trial.subject
    result = enhance(
        trial.keypoints, subject.height_m, subject.mass_kg, EnhancerConfig(model=config.enhancer)
    )
    return result.markers.merged(trial.keypoints), "lstm", time.perf_counter() - t0


def _scaled_on_itself(
    motion: str, markers: MarkerTrajectories, trial: SyntheticTrial, cdir: Path
) -> tuple[ScalingResult, dict[str, object]]:
    """Scale on the motion's own markers, as a session without a static trial is."""
    path = write_trc(cdir / "markers.trc", markers)
    sources = scaling_sources(None, [(motion, path)], "lstm")
    s = trial.subject
    scaled = scale_on_sources(sources, s.height_m, s.mass_kg, cdir, "lstm")
    return scaled.result, scaled.source.describe()


def run_motion(motion: str, index: int, config: AccuracyConfig, workdir: Path) -> dict:
    seed = config.seed + index
    duration = config.quick_duration_s if config.quick else None
    static = synthesize_trial("static", seed, noise_mm=config.noise_mm)
    trial = synthesize_trial(motion, seed, noise_mm=config.noise_mm, duration_s=duration)
    subject = trial.subject
    out: dict[str, dict] = {}
    enhanced: tuple[MarkerTrajectories, str, float] | None = None
    for condition in CONDITIONS:
        cdir = workdir / motion / condition
        cdir.mkdir(parents=True, exist_ok=True)
        if condition == "no_static":  # the enhanced trial again, scaled on itself
            assert enhanced is not None  # "enhanced" comes first in CONDITIONS
            trial_in, markerset, t_trial = enhanced
            t0 = time.perf_counter()
            scaled, scaled_on = _scaled_on_itself(motion, trial_in, trial, cdir)
        else:
            static_in, markerset, t_static = _condition_inputs(condition, static, config)
            trial_in, _, t_trial = _condition_inputs(condition, trial, config)
            if condition == "enhanced":
                enhanced = (trial_in, markerset, t_trial)
            t0 = time.perf_counter()
            scaled = scale_model(
                static_in, subject.height_m, subject.mass_kg, cdir, markerset=markerset
            )
            t_trial += t_static
            scaled_on = None
        ik = run_ik(scaled.model_path, trial_in, cdir, markerset=markerset, name=motion)
        seconds = time.perf_counter() - t0 + t_trial
        err = kinematic_error(trial.coordinates, ik.coordinates)
        out[condition] = {**err.summary(), "seconds": seconds, "per_dof_deg": err.rot_rmse_deg}
        if scaled_on is not None:
            out[condition]["scaled_on"] = scaled_on
    return out


def _aggregate(rows: list[dict[str, float]]) -> dict[str, float]:
    return {
        "rot_mean_deg": float(np.mean([r["rot_mean_deg"] for r in rows])),
        "rot_max_deg": float(np.max([r["rot_max_deg"] for r in rows])),
        "trans_mean_mm": float(np.mean([r["trans_mean_mm"] for r in rows])),
        "seconds": float(np.sum([r["seconds"] for r in rows])),
    }


def no_static_gap(motion: dict) -> dict[str, object]:
    """How much worse ``no_static`` is than ``enhanced`` (the same markers scaled on the static
    trial): mean error, worst DOF, and the DOF that lost most; ``met``: within the targets."""
    static, itself = motion["enhanced"], motion["no_static"]
    per_dof = {d: itself["per_dof_deg"][d] - v for d, v in static["per_dof_deg"].items()}
    dof = max(per_dof, key=lambda d: per_dof[d])
    mean = itself["rot_mean_deg"] - static["rot_mean_deg"]
    return {
        "mean_delta_deg": float(mean),
        "worst_delta_deg": float(itself["rot_max_deg"] - static["rot_max_deg"]),
        "dof_delta_deg": float(per_dof[dof]),
        "dof": dof,
        "met": bool(mean <= NO_STATIC_MEAN_DEG and per_dof[dof] <= NO_STATIC_DOF_DEG),
    }


def run(
    config: AccuracyConfig, workdir: Path | None = None, progress: Progress | None = None
) -> dict:
    """Run the benchmark; returns the JSON-ready result."""
    names = config.motion_names()
    motions: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="markerflow-bench-") as tmp:
        root = Path(workdir) if workdir else Path(tmp)
        for i, name in enumerate(names):
            if progress:
                progress(name)
            motions[name] = run_motion(name, i, config, root)
    groups = {
        "overall": names,
        "in_distribution": tuple(n for n in names if MOTIONS[n].in_distribution),
        "out_of_distribution": tuple(n for n in names if not MOTIONS[n].in_distribution),
    }
    summary = {
        group: {c: _aggregate([motions[n][c] for n in members]) for c in CONDITIONS}
        for group, members in groups.items()
        if members
    }
    gaps = {n: no_static_gap(r) for n, r in motions.items()}
    return {
        "motions": motions,
        "no_static": {
            "motions": gaps,
            "targets": {"mean_deg": NO_STATIC_MEAN_DEG, "dof_deg": NO_STATIC_DOF_DEG},
            "met": all(g["met"] for g in gaps.values()),
        },
        "overall": summary["overall"],
        "groups": {k: v for k, v in summary.items() if k != "overall"},
        "config": {
            "quick": config.quick,
            "noise_mm": config.noise_mm,
            "seed": config.seed,
            "enhancer": config.enhancer,
        },
        "reference": {"paper_table_ii": PAPER_TABLE_II},
    }


def markdown_table(result: dict) -> str:
    head = (
        "| motion | dist | true rot mean/max (°) | enhanced rot mean/max (°) "
        "| keypoints rot mean/max (°) | trans true/enh/kp (mm) | s true/enh/kp |"
    )
    lines = [head, "|" + "---|" * 7]

    def row(name: str, dist: str, r: dict) -> str:
        t, e, k = (r[c] for c in ("true", "enhanced", "keypoints"))
        return (
            f"| {name} | {dist} | {t['rot_mean_deg']:.2f} / {t['rot_max_deg']:.2f} "
            f"| {e['rot_mean_deg']:.2f} / {e['rot_max_deg']:.2f} "
            f"| {k['rot_mean_deg']:.2f} / {k['rot_max_deg']:.2f} "
            f"| {t['trans_mean_mm']:.1f} / {e['trans_mean_mm']:.1f} / {k['trans_mean_mm']:.1f} "
            f"| {t['seconds']:.1f} / {e['seconds']:.1f} / {k['seconds']:.1f} |"
        )

    for name, r in result["motions"].items():
        lines.append(row(name, "in" if MOTIONS[name].in_distribution else "OOD", r))
    for group, r in result["groups"].items():
        lines.append(row(f"**{group}**", "", r))
    lines.append(row("**overall**", "", result["overall"]))
    lines += [
        "",
        "Paper, Table II (accuracy task, real video, 4 in-distribution activities):",
        "",
        "| input to IK | rot mean (°) | rot max (°) | trans mean (mm) |",
        "|---|---|---|---|",
    ]
    for name, r in PAPER_TABLE_II.items():
        lines.append(
            f"| {name} | {r['rot_mean_deg']} | {r['rot_max_deg']} | {r['trans_mean_mm']} |"
        )
    lines += ["", *no_static_table(result)]
    return "\n".join(lines)


def write_json(result: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(path)


def no_static_table(result: dict) -> list[str]:
    """Markdown: the enhanced markers scaled on the static trial vs on the motion itself."""
    ns = result["no_static"]
    t = ns["targets"]
    lines = [
        f"Without a static trial (target: mean within {t['mean_deg']:g}°, "
        f"no DOF more than {t['dof_deg']:g}° worse):",
        "",
        "| motion | static mean/max (°) | no static mean/max (°) | Δ mean (°) "
        "| Δ worst DOF (°) | most lost DOF (°) | scaled on | met |",
        "|" + "---|" * 8,
    ]
    for name, g in ns["motions"].items():
        e, n = result["motions"][name]["enhanced"], result["motions"][name]["no_static"]
        on = n.get("scaled_on", {})
        lines.append(
            f"| {name} | {e['rot_mean_deg']:.2f} / {e['rot_max_deg']:.2f} "
            f"| {n['rot_mean_deg']:.2f} / {n['rot_max_deg']:.2f} "
            f"| {g['mean_delta_deg']:+.2f} | {g['worst_delta_deg']:+.2f} "
            f"| {g['dof']} {g['dof_delta_deg']:+.2f} | {on.get('frames', '?')} frames "
            f"| {'yes' if g['met'] else 'NO'} |"
        )
    e, n = result["overall"]["enhanced"], result["overall"]["no_static"]
    lines.append(
        f"| **overall** | {e['rot_mean_deg']:.2f} / {e['rot_max_deg']:.2f} "
        f"| {n['rot_mean_deg']:.2f} / {n['rot_max_deg']:.2f} "
        f"| {n['rot_mean_deg'] - e['rot_mean_deg']:+.2f} "
        f"| {n['rot_max_deg'] - e['rot_max_deg']:+.2f} | | | "
        f"{'yes' if ns['met'] else 'NO'} |"
    )
    return lines
