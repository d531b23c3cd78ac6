"""`markerflow bench uncertainty`: are the stated per-DOF intervals right, against known truth?

Synthetic 2D-keypoint sessions (pipeline.synthetic.faults: hardware-synced cameras of a
virtual rig, a static and a dynamic trial) with 2, 3 and 4 cameras, each in four conditions:
``clean`` (2 px detector noise), ``noisy`` (5 px), ``moved`` (one camera turned 3 deg from its
calibration) and ``swapped`` (a stretch of left/right swaps in one view). Each is processed
with the default run config, uncertainty step included, and every DOF's true RMSE is set
against the stated 1-sigma and 95% bound: coverage is the fraction of DOF-trials whose true
RMSE lies inside them. Calibration is the point: a 95% bound should hold about 95% of the time,
not always with huge intervals, so the mean bound is reported against the mean true RMSE.

``--fit`` refits pipeline/uncertainty/calibration.json on the fitting seeds, then evaluates on
the held-out evaluation seeds (disjoint; both in the benchmark range, never trained on).
"""

from __future__ import annotations

import json
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import RunConfig
from pipeline.io.mot import read_mot
from pipeline.metrics import kinematic_error
from pipeline.report import read_report
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.seeds import UNCERTAINTY_BENCH_SEED
from pipeline.synthetic.trials import synthesize_trial
from pipeline.uncertainty.intervals import (
    RIG_CLASSES,
    Calibration,
    ClassCalibration,
    calibration_from_dict,
    rig_class,
)
from pipeline.uncertainty.step import step_uncertainty

CONDITIONS = ("clean", "noisy", "moved", "swapped")
#: The issue's targets: coverage of the 95% bound and of 1-sigma, and the mean bound's size.
TARGET_95 = (0.85, 0.99)
TARGET_68 = (0.55, 0.80)
MAX_BOUND_OVER_RMSE = 2.5
Progress = Callable[[str], None]
#: Fitting seeds start here past the evaluation seeds (never the same sessions).
FIT_SEED_OFFSET = 1000


@dataclass(frozen=True)
class UncertaintyBenchConfig:
    cameras: tuple[int, ...] = (2, 3, 4)
    conditions: tuple[str, ...] = CONDITIONS
    motions: tuple[str, ...] = ("walk", "squat")
    duration_s: float = 2.0
    #: Evaluation seeds (per camera count, condition and motion); fitting seeds follow them.
    seeds: int = 1
    fit_seeds: int = 1
    seed: int = UNCERTAINTY_BENCH_SEED


def faults(condition: str, n_cameras: int) -> tuple[Faults, float]:
    """The condition's faults and detector noise (px)."""
    if condition == "clean":
        return Faults(), 2.0
    if condition == "noisy":
        return Faults(), 5.0
    if condition == "moved":
        return Faults(pan_deg={f"cam{n_cameras - 1}": 3.0}), 2.0
    if condition == "swapped":
        return Faults(swaps={"cam0": ((30, 60),)}), 2.0
    raise ValueError(f"unknown condition {condition!r}; choose from {', '.join(CONDITIONS)}")


def run_case(
    root: Path, n_cameras: int, condition: str, motion: str, seed: int, config: RunConfig
) -> list[dict[str, Any]]:
    """One session processed, a row per DOF with its true RMSE and stated interval. When
    ``root`` holds the session processed already (a workdir kept from an earlier run), only
    the uncertainty step runs again, on its kinematics: the step is what is measured."""
    done = root / "out" / motion / "report.json"
    if done.is_file() and (root / "session.json").is_file():
        report = read_report(done)
        if report.status == "done":
            session = load_session(root)
            trial = next(t for t in session.trials if t.name == motion)
            # the step's new result in the kept report, read back through the schema
            doc = report.model_dump()
            doc["steps"]["uncertainty"] = step_uncertainty(session, trial, root / "out", config)
            report = read_report(doc)
    else:
        fault, noise_px = faults(condition, n_cameras)
        write_fault_session(
            root,
            fault,
            seed=seed,
            n_cameras=n_cameras,
            motions=(motion,),
            duration_s=2.0,
            static_frames=150,
            noise_px=noise_px,
            sync="none",
        )
        report = read_report(process_session(load_session(root), root / "out", config)[motion])
    case = f"{n_cameras} {condition} {motion} {seed}"
    if report.status != "done":
        return [{"case": case, "error": report.error}]
    if report.steps.uncertainty is None:
        return [{"case": case, "error": "the uncertainty step did not run"}]
    truth = synthesize_trial(motion, seed, duration_s=2.0).coordinates
    est = read_mot(root / "out" / motion / "kinematics.mot")
    err = kinematic_error(truth, est).rot_rmse_deg
    unc = report.steps.uncertainty
    written = report.step("uncertainty")  # the step's fields the schema does not type
    return [
        {
            "cameras": n_cameras,
            "condition": condition,
            "motion": motion,
            "seed": seed,
            "cameras_re_solved": len(written["cameras_re_solved"]),
            "dof": dof,
            "rmse_deg": err[dof],
            "measured_deg": v.measured_deg,
            "sigma_deg": v.sigma_deg,
            "bound95_deg": v.bound95_deg,
            "flagged": written["flagged"],
            "flags": [f["reason"] for f in written["flags"]],
        }
        for dof, v in unc.dofs.items()
        if dof in err
    ]


def collect(
    config: UncertaintyBenchConfig,
    seeds: Sequence[int],
    workdir: Path,
    progress: Progress | None = None,
) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    run_config = RunConfig()
    for n in config.cameras:
        for condition in config.conditions:
            for motion in config.motions:
                for seed in seeds:
                    label = f"{n} cameras, {condition}, {motion}, seed {seed}"
                    if progress:
                        progress(label)
                    root = workdir / f"{n}-{condition}-{motion}-{seed}"
                    rows += run_case(root, n, condition, motion, seed, run_config)
    return rows


#: The spread scales tried for each class of rig (0: the DOF's typical error alone).
SPREAD_SCALES = (0.0, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
#: The least spread scale of a class, whatever the synthetic fit prefers. Set from the real
#: sample, not from truth: synthetic pairs err mostly by the error every re-solve shares, so
#: their fit weighs the spread at 0.75 (a 95% bound 1.58x the RMSE; 1.99x at 1.5), but the
#: real recording's pairs disagree far more between views than synthetic ones and, at 0.75,
#: half of them had more than 20% of their DOFs farther from the 4-camera result than their
#: own 95% bound (`bench consistency`, docs/uncertainty.md). 1.5 is the least on the grid that
#: covers at least 80% of every pair's DOFs there.
MIN_SPREAD_SCALE: dict[str, float] = {"pair": 1.5}


def fit(rows: Sequence[dict[str, Any]], fitted_on: str) -> Calibration:
    """The calibration that makes the 95% bound tightest at 95% coverage on ``rows``: each
    DOF's typical RMSE (its mean over every row), then per class of rig the weight of the
    measured spread (a grid, from :data:`MIN_SPREAD_SCALE` up) and the quantiles that set
    1-sigma and the 95% bound.

    The mean, not the median: a DOF's error differs by motion (pelvis tilt is 13 deg off in a
    squat, a few in a walk), and the median of such a mixture sits on whichever motion the
    fitting subjects lean to. Fitted on two of four fitting seeds and checked on the other two
    (four ways), 1-sigma covered 56-74% of the 3- and 4-camera rows with the median, 60-70%
    with the mean."""
    good = [r for r in rows if "error" not in r]
    dofs = sorted({r["dof"] for r in good})
    typical = {d: float(np.mean([r["rmse_deg"] for r in good if r["dof"] == d])) for d in dofs}
    classes = {}
    for name in RIG_CLASSES:
        sel = [r for r in good if rig_class(r["cameras_re_solved"]) == name]
        if not sel:
            raise ValueError(f"no {name} rows to fit the uncertainty calibration on")
        true = np.array([r["rmse_deg"] for r in sel])
        typ = np.array([typical[r["dof"]] for r in sel])
        measured = np.array([r["measured_deg"] for r in sel])
        scales = [k for k in SPREAD_SCALES if k >= MIN_SPREAD_SCALE.get(name, 0.0)]
        sizes = []
        for k in scales:
            raw = np.hypot(typ, k * measured)
            sizes.append(float(np.quantile(true / raw, 0.95) * raw.mean() / true.mean()))
        k = scales[int(np.argmin(sizes))]
        ratio = true / np.hypot(typ, k * measured)
        classes[name] = ClassCalibration(
            spread_scale=k,
            q68=round(float(np.quantile(ratio, 0.68)), 4),
            q95=round(float(np.quantile(ratio, 0.95)), 4),
        )
    return Calibration(
        version=f"fit-{len(good)}",
        typical_deg={d: round(v, 3) for d, v in typical.items()},
        default_typical_deg=round(float(np.median(list(typical.values()))), 3),
        classes=classes,
        fitted_on=fitted_on,
    )


def coverage(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per camera count (and all): coverage of 1-sigma and of the 95% bound, interval sizes."""
    good = [r for r in rows if "error" not in r]
    out: dict[str, Any] = {}
    for key in [*sorted({r["cameras"] for r in good}), "all"]:
        sel = [r for r in good if key == "all" or r["cameras"] == key]
        true = np.array([r["rmse_deg"] for r in sel])
        sigma = np.array([r["sigma_deg"] for r in sel])
        bound = np.array([r["bound95_deg"] for r in sel])
        out[str(key)] = {
            "dof_trials": len(sel),
            "coverage_68": float(np.mean(true <= sigma)),
            "coverage_95": float(np.mean(true <= bound)),
            "mean_rmse_deg": float(true.mean()),
            "mean_sigma_deg": float(sigma.mean()),
            "mean_bound95_deg": float(bound.mean()),
            "bound95_over_rmse": float(bound.mean() / true.mean()),
            "sigma_over_rmse": float(sigma.mean() / true.mean()),
        }
    return out


def flag_table(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per condition: the fraction of trials flagged (a trial counted once)."""
    trials: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        if "error" not in r:
            trials[(r["cameras"], r["condition"], r["motion"], r["seed"])] = r
    out: dict[str, dict[str, float]] = {}
    for condition in sorted({k[1] for k in trials}):
        sel = [r for k, r in trials.items() if k[1] == condition]
        out[condition] = {
            "trials": len(sel),
            "flagged": float(np.mean([r["flagged"] for r in sel])),
            "camera_flag": float(np.mean(["camera" in r["flags"] for r in sel])),
        }
    return out


def run(
    config: UncertaintyBenchConfig,
    workdir: Path | None = None,
    refit: Path | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Evaluate (after refitting into ``refit`` when given) and return the JSON-ready result."""
    eval_seeds = [config.seed + i for i in range(config.seeds)]
    fit_seeds = [config.seed + FIT_SEED_OFFSET + i for i in range(config.fit_seeds)]
    result: dict[str, Any] = {
        "config": {
            "cameras": list(config.cameras),
            "conditions": list(config.conditions),
            "motions": list(config.motions),
            "eval_seeds": eval_seeds,
            "fit_seeds": fit_seeds if refit else [],
        }
    }
    with tempfile.TemporaryDirectory(prefix="markerflow-bench-unc-") as tmp:
        root = Path(workdir or tmp)
        if refit is not None:
            fit_rows = collect(config, fit_seeds, root / "fit", progress)
            calibration = fit(fit_rows, f"bench uncertainty seeds {fit_seeds}, {config}")
            refit.write_text(json.dumps(calibration.to_dict(), indent=2) + "\n")
            from pipeline.uncertainty.intervals import shipped_calibration

            shipped_calibration.cache_clear()
            result["fit"] = {"calibration": calibration.to_dict(), "rows": len(fit_rows)}
        rows = collect(config, eval_seeds, root / "eval", progress)
    result["coverage"] = coverage(rows)
    result["flags"] = flag_table(rows)
    result["errors"] = [r for r in rows if "error" in r]
    result["rows"] = rows
    return result


def load_calibration(path: Path) -> Calibration:
    return calibration_from_dict(json.loads(path.read_text()))


def summary(result: dict[str, Any]) -> str:
    lines = [
        "| cameras | DOF-trials | in 1-sigma | in 95% bound | mean true RMSE (deg) "
        "| mean 1-sigma | mean 95% bound | bound / RMSE |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, c in result["coverage"].items():
        lines.append(
            f"| {key} | {c['dof_trials']} | {100 * c['coverage_68']:.0f}% "
            f"| {100 * c['coverage_95']:.0f}% | {c['mean_rmse_deg']:.2f} "
            f"| {c['mean_sigma_deg']:.2f} | {c['mean_bound95_deg']:.2f} "
            f"| {c['bound95_over_rmse']:.2f} |"
        )
    lines += ["", "| condition | trials | flagged | a camera flagged |", "|---|---|---|---|"]
    for condition, f in result["flags"].items():
        lines.append(
            f"| {condition} | {f['trials']} | {100 * f['flagged']:.0f}% "
            f"| {100 * f['camera_flag']:.0f}% |"
        )
    lines.append(
        f"targets: 95% bound {TARGET_95[0]:.0%}-{TARGET_95[1]:.0%}, 1-sigma "
        f"{TARGET_68[0]:.0%}-{TARGET_68[1]:.0%}, bound/RMSE <= {MAX_BOUND_OVER_RMSE}"
    )
    for e in result["errors"]:
        lines.append(f"failed: {e['case']}: {e['error']}")
    return "\n".join(lines)
