"""`markerflow bench enhancers`: every registered enhancer side by side.

Two measures per enhancer. Test-set RMSE (mm, per coordinate; body and arm): the ``small``
preset's test split (its two held-out base subjects; library + procedural motion) with the
same fixed rotations and 18 mm noise for all. Kinematics: the benchmarks.accuracy protocol for
its "enhanced" condition (same motions, seeds from BENCH_SEED, static trial for scaling, 18 mm
noise, OpenSim scaling + IK on the enhanced markers merged with the keypoints), every enhancer
on the very same synthetic trials, summarized in- and out-of-distribution and overall.
Placement: the same kinematics on keypoints placed where no enhancer was trained to expect
them (training.placement): v0.3's fitted placement, BlazePose's, and random per-subject
2-4 cm shifts per keypoint, in each segment's frame, static and dynamic trial alike; the
same noise draws as the standard condition. BlazePose detects no small toe, so on its
placement the small toes are derived from the placed heel, foot index and ankle by
SMALL_TOE_RULE, as a real BlazePose run derives them; an enhancer without small toes in its
feature set ignores them. Unregistered model folders can be added as candidates (used right
after training).
"""

from __future__ import annotations

import json
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.accuracy import AccuracyConfig
from models.registry import load_registry
from pipeline.enhancement.enhancer import enhance, load_enhancer
from pipeline.errors import PipelineError
from pipeline.markers import DEFAULT_FEATURES
from pipeline.metrics import kinematic_error
from pipeline.opensim.ik import run_ik
from pipeline.opensim.scaling import scale_model
from pipeline.stage_configs import EnhancerConfig
from pipeline.synthetic.motions import MOTIONS
from pipeline.synthetic.seeds import BENCH_SEED
from pipeline.synthetic.subjects import Subject
from pipeline.synthetic.trials import SyntheticTrial, synthesize_trial
from pipeline.trajectories import MarkerTrajectories

REFERENCE = "opencap-v0.3"
GROUPS = ("in_distribution", "out_of_distribution", "overall")
#: Placement conditions: a placement file's name, or "shifted" (random, per subject).
PLACEMENTS = ("v03_fitted", "blazepose", "shifted")
#: Placements of detectors without small toes: theirs are derived (SMALL_TOE_RULE).
DERIVED_TOE_PLACEMENTS = ("blazepose",)
SHIFT_RANGE_M = (0.02, 0.04)
#: The paper's benchmark activities (Falisse et al. Table II): the placement condition's motions.
PLACEMENT_MOTIONS = ("walk", "run", "squat", "sit_to_stand", "drop_jump")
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
    #: Placement conditions to run (() = none).
    placements: tuple[str, ...] = PLACEMENTS
    #: Motions of the placement condition; () = PLACEMENT_MOTIONS, or ``motions`` if given.
    placement_motions: tuple[str, ...] = ()


def load_enhancers(config: EnhancersBenchConfig) -> dict[str, object]:
    from training.evaluate import local_enhancer

    names = config.enhancers or tuple(m.name for m in load_registry().of_kind("enhancer"))
    out: dict[str, object] = {n: load_enhancer(n) for n in names}
    for name, folder in config.candidates:
        out[name] = local_enhancer(folder, name, "candidate")
    return out


def _enhanced(
    name: str, enhancer: object, keypoints: MarkerTrajectories, subject: Subject, registered: bool
) -> MarkerTrajectories:
    from training.evaluate import enhance_with

    s = subject
    if registered:
        markers = enhance(keypoints, s.height_m, s.mass_kg, EnhancerConfig(model=name)).markers
    else:
        markers = enhance_with(enhancer, keypoints, s.height_m, s.mass_kg)  # type: ignore[arg-type]
    return markers.merged(keypoints)


def score(
    name: str,
    enhancer: object,
    static_kp: MarkerTrajectories,
    trial_kp: MarkerTrajectories,
    trial: SyntheticTrial,
    registered: bool,
    cdir: Path,
) -> dict:
    """Scale on the static keypoints' markers, IK on the trial's, error against the truth."""
    t0 = time.perf_counter()
    s = trial.subject
    try:
        static_in = _enhanced(name, enhancer, static_kp, s, registered)
        trial_in = _enhanced(name, enhancer, trial_kp, s, registered)
        scaled = scale_model(static_in, s.height_m, s.mass_kg, cdir, markerset="lstm")
        ik = run_ik(scaled.model_path, trial_in, cdir, markerset="lstm", name=trial.motion)
    except PipelineError as exc:  # a bad enhancer fails scaling: record, go on
        return {"error": str(exc), "seconds": time.perf_counter() - t0}
    err = kinematic_error(trial.coordinates, ik.coordinates)
    worst = max(err.rot_rmse_deg, key=err.rot_rmse_deg.__getitem__)
    return {**err.summary(), "worst_dof": worst, "seconds": time.perf_counter() - t0}


def _acc(config: EnhancersBenchConfig) -> AccuracyConfig:
    return AccuracyConfig(
        quick=config.quick,
        noise_mm=config.noise_mm,
        seed=config.seed,
        quick_duration_s=config.quick_duration_s,
        motions=config.motions,
    )


def _trials(acc: AccuracyConfig, motion: str) -> tuple[SyntheticTrial, SyntheticTrial]:
    """The static and dynamic trial benchmarks.accuracy.run_motion uses for ``motion`` (the
    full motion list's seed when ``motion`` is not among ``acc``'s)."""
    names = acc.motion_names()
    if motion not in names:
        names = AccuracyConfig().motion_names()
    seed = acc.seed + names.index(motion)
    duration = acc.quick_duration_s if acc.quick else None
    static = synthesize_trial("static", seed, noise_mm=acc.noise_mm)
    trial = synthesize_trial(motion, seed, noise_mm=acc.noise_mm, duration_s=duration)
    return static, trial


def placed_keypoints(trial: SyntheticTrial, offsets_m: np.ndarray) -> MarkerTrajectories:
    """The trial's noisy keypoints with each clean keypoint moved by its ``(19, 3)``
    generic-frame offset (scaled with the subject); the noise draw is the trial's own."""
    from training.placement import shift_keypoints, trial_rotations

    clean = trial.keypoints_clean.positions
    rot = trial_rotations(trial.subject, trial.coordinates)
    moved = shift_keypoints(clean, rot, offsets_m * trial.subject.scale)
    kp = trial.keypoints
    return MarkerTrajectories(kp.names, kp.positions + (moved - clean), kp.rate_hz, kp.times)


def with_derived_small_toes(kp: MarkerTrajectories) -> MarkerTrajectories:
    """``kp`` with RSmallToe/LSmallToe replaced by SMALL_TOE_RULE applied to its own heel, big
    toe (BlazePose's foot index) and ankle, as a BlazePose run derives them."""
    from pipeline.pose.blazepose_decoding import small_toe

    pos = kp.positions.copy()
    for side in "RL":
        heel, tip, ankle = (pos[:, kp.names.index(side + n)] for n in ("Heel", "BigToe", "Ankle"))
        pos[:, kp.names.index(side + "SmallToe")] = small_toe(heel, tip, ankle, side)
    return MarkerTrajectories(kp.names, pos, kp.rate_hz, kp.times)


def placement_offsets(condition: str, subject_seed: int) -> np.ndarray:
    """``(19, 3)`` offsets of a placement condition for one bench subject."""
    from training.placement import load_placement, random_offsets

    if condition == "shifted":
        rng = np.random.default_rng(np.random.SeedSequence([subject_seed, 0x5A1F7]))
        return random_offsets(rng, *SHIFT_RANGE_M)
    return load_placement(condition).offsets_m


def placement(
    config: EnhancersBenchConfig,
    enhancers: dict[str, object],
    workdir: Path,
    progress: Progress | None = None,
) -> dict[str, dict[str, dict]]:
    """Per enhancer, per placement condition, per motion: the kinematics row."""
    acc = _acc(config)
    motions = config.placement_motions or config.motions or PLACEMENT_MOTIONS
    registered = {m.name for m in load_registry().of_kind("enhancer")}
    rows: dict[str, dict[str, dict]] = {n: {c: {} for c in config.placements} for n in enhancers}
    for motion in motions:
        static, trial = _trials(acc, motion)
        for cond in config.placements:
            if progress:
                progress(f"{motion} ({cond})")
            offsets = placement_offsets(cond, trial.subject.seed)
            static_kp, trial_kp = (
                placed_keypoints(static, offsets),
                placed_keypoints(trial, offsets),
            )
            if cond in DERIVED_TOE_PLACEMENTS:
                static_kp, trial_kp = map(with_derived_small_toes, (static_kp, trial_kp))
            for name, enh in enhancers.items():
                cdir = workdir / "placement" / cond / name / motion
                rows[name][cond][motion] = score(
                    name, enh, static_kp, trial_kp, trial, name in registered, cdir
                )
    return rows


def kinematics(
    config: EnhancersBenchConfig,
    enhancers: dict[str, object],
    workdir: Path,
    progress: Progress | None = None,
) -> dict[str, dict]:
    """Per enhancer, per motion: rot mean/max (deg), trans mean (mm), seconds."""
    acc = _acc(config)
    registered = {m.name for m in load_registry().of_kind("enhancer")}
    rows: dict[str, dict] = {n: {} for n in enhancers}
    for motion in acc.motion_names():
        if progress:
            progress(motion)
        static, trial = _trials(acc, motion)  # exactly benchmarks.accuracy.run_motion's trials
        for name, enh in enhancers.items():
            cdir = workdir / name / motion
            rows[name][motion] = score(
                name, enh, static.keypoints, trial.keypoints, trial, name in registered, cdir
            )
    return rows


def summarize_rows(members: list[dict]) -> dict[str, float]:
    """Kinematics rows -> their mean rot/trans RMSE and worst DOF; failed rows counted."""
    rows = [r for r in members if "error" not in r]
    failed = len(members) - len(rows)
    if not rows:
        return {
            "rot_mean_deg": float("nan"),
            "rot_max_deg": float("nan"),
            "trans_mean_mm": float("nan"),
            "failed": failed,
        }
    return {
        "failed": failed,
        "rot_mean_deg": float(np.mean([r["rot_mean_deg"] for r in rows])),
        "rot_max_deg": float(np.max([r["rot_max_deg"] for r in rows])),
        "trans_mean_mm": float(np.mean([r["trans_mean_mm"] for r in rows])),
    }


def summarize(per_motion: dict[str, dict]) -> dict[str, dict[str, float]]:
    names = tuple(per_motion)
    groups = {
        "in_distribution": [n for n in names if MOTIONS[n].in_distribution],
        "out_of_distribution": [n for n in names if not MOTIONS[n].in_distribution],
        "overall": list(names),
    }
    return {
        group: summarize_rows([per_motion[n] for n in members])
        for group, members in groups.items()
        if members
    }


def run(
    config: EnhancersBenchConfig, workdir: Path | None = None, progress: Progress | None = None
) -> dict:
    """The JSON-ready result: ``{"enhancers": {name: {...}}, "reference": ..., ...}``."""
    from training.dataset import synthesize_split
    from training.evaluate import heldout_rmse_mm
    from training.presets import get_preset

    t0 = time.perf_counter()
    enhancers = load_enhancers(config)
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
        result["enhancers"][name] = {
            "features": enh.features,  # type: ignore[attr-defined]
            "test_rmse_mm": heldout_rmse_mm(enh, ws, config.noise_mm),  # type: ignore[arg-type]
        }
    if config.kinematics:
        with tempfile.TemporaryDirectory(prefix="markerflow-enh-") as tmp:
            rows = kinematics(config, enhancers, Path(workdir) if workdir else Path(tmp), progress)
        for name, per_motion in rows.items():
            result["enhancers"][name]["kinematics"] = summarize(per_motion)
            result["enhancers"][name]["motions"] = per_motion
    if config.placements:
        with tempfile.TemporaryDirectory(prefix="markerflow-enh-") as tmp:
            placed = placement(config, enhancers, Path(workdir) if workdir else Path(tmp), progress)
        for name, by_cond in placed.items():
            e = result["enhancers"][name]
            e["placement"] = {c: summarize(rows_)["overall"] for c, rows_ in by_cond.items()}
            e["placement_motions"] = by_cond
    result["config"] = {
        "quick": config.quick,
        "noise_mm": config.noise_mm,
        "seed": config.seed,
        "test_windows": int(ws.n_windows),
        "test_set": "preset small, split test",
        "placements": list(config.placements),
        "derived_small_toes": [p for p in config.placements if p in DERIVED_TOE_PLACEMENTS],
        "placement_shift_m": list(SHIFT_RANGE_M),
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
        if e.get("features", DEFAULT_FEATURES) != DEFAULT_FEATURES:
            mark += f" ({e['features']})"
        rmse = e["test_rmse_mm"]
        row = f"| {name}{mark} | {rmse['body']:.1f} / {rmse['arm']:.1f} |"
        for g in groups:
            row += _cells(e.get("kinematics", {}).get(g))
        lines.append(row)
    return "\n".join(lines + _placement_table(result))


def _cells(k: dict | None) -> str:
    """Two table cells: rot mean / max (failed count), trans mean."""
    if not k:
        return " – | – |"
    failed = f" ({k['failed']} failed)" if k.get("failed") else ""
    return f" {k['rot_mean_deg']:.2f} / {k['rot_max_deg']:.2f}{failed} | {k['trans_mean_mm']:.1f} |"


def _placement_table(result: dict) -> list[str]:
    conds = [
        c
        for c in PLACEMENTS
        if any(c in e.get("placement", {}) for e in result["enhancers"].values())
    ]
    if not conds:
        return []
    lines = [
        "",
        "| enhancer | "
        + " | ".join(f"{c} rot mean / max (°) | {c} trans (mm)" for c in conds)
        + " |",
    ]
    lines.append("|" + "---|" * (1 + 2 * len(conds)))
    for name, e in result["enhancers"].items():
        row = f"| {name} |"
        for c in conds:
            row += _cells(e.get("placement", {}).get(c))
        lines.append(row)
    return lines


def write_json(result: dict, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(path)
    return path
