"""`bench enhancers --c3d FILE`: real marker-based motion driving a bench subject.

The synthetic benchmark's motions come from our own library. Here each C3D recording (real
motion capture, e.g. the CMU files) is converted to coordinates of the Pose2Sim model
(:mod:`pipeline.opensim.mocap`: marker placer on a still frame, then IK), resampled to 60 Hz,
cut to its first ``window_s`` seconds after ``skip_s``, and performed by a bench subject
(held-out seed, :func:`pipeline.synthetic.trials.trial_from_coordinates`) with the same 18 mm
keypoint noise. Each enhancer is then scored exactly as in the synthetic benchmark: scaling on
the subject's static trial, IK on the enhanced markers, RMSE per DOF against the coordinates
that drove the body.

Whether a file was in an enhancer's training data is read from its model card
(``data.c3d_files``) and reported as ``in_training``: true, false, or null where the card
does not say (OpenCap's v0.3 was trained on its own dataset, which includes parts of the CMU
database). Only files outside an enhancer's training are held-out real motion for it.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.enhancers import score, summarize_rows
from models.registry import RegistryError, load_registry
from pipeline.synthetic.seeds import BENCH_SEED
from pipeline.synthetic.trials import synthesize_trial, trial_from_coordinates
from pipeline.trajectories import Coordinates

Progress = Callable[[str], None]
#: Seeds of the real-motion subjects: after the synthetic benchmark's, still held out.
SEED_OFFSET = 500


@dataclass(frozen=True)
class RealMotionConfig:
    c3d_files: tuple[str, ...]
    window_s: float = 10.0
    skip_s: float = 1.0
    noise_mm: float = 18.0
    seed: int = BENCH_SEED + SEED_OFFSET


def window(coords: Coordinates, skip_s: float, window_s: float) -> Coordinates:
    """``window_s`` seconds from ``skip_s`` (earlier if the recording is short), from t = 0."""
    span = float(coords.times[-1] - coords.times[0])
    start = max(0.0, min(skip_s, span - window_s))
    keep = (coords.times >= coords.times[0] + start - 1e-9) & (
        coords.times <= coords.times[0] + start + window_s + 1e-9
    )
    times = coords.times[keep]
    return Coordinates(coords.names, coords.values[keep], times - times[0])


def converted(path: Path, workdir: Path) -> Path:
    """The recording's .mot, converted once and kept under ``workdir/mocap``."""
    from training.sources import convert_c3d

    return Path(convert_c3d(str(path), workdir)[1])


def trained_on(name: str) -> list[str] | None:
    """The C3D files (names) a registered enhancer's card says it was trained on; None when
    it has no card of ours."""
    try:
        entry = load_registry().get(name)
    except RegistryError:
        return None
    card = entry.directory() / "card.json"
    if not card.is_file():
        return None
    return [Path(f).name for f in json.loads(card.read_text())["data"].get("c3d_files", [])]


def run(
    config: RealMotionConfig,
    enhancers: dict[str, object],
    registered: set[str],
    workdir: Path,
    progress: Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """Per enhancer: ``files.{STEM}`` kinematics rows (with ``in_training``), and
    ``held_out`` / ``all`` summaries (rot_mean_deg, rot_max_deg = worst DOF, trans_mean_mm)."""
    from training.sources import read_coordinates

    out: dict[str, dict[str, Any]] = {n: {"files": {}} for n in enhancers}
    training = {n: trained_on(n) for n in enhancers}
    for i, path in enumerate(Path(p) for p in config.c3d_files):
        if progress:
            progress(f"real motion: {path.name}")
        coords = window(
            read_coordinates(converted(path, workdir), 60.0), config.skip_s, config.window_s
        )
        seed = config.seed + i
        static = synthesize_trial("static", seed, noise_mm=config.noise_mm)
        trial = trial_from_coordinates(path.stem, coords, seed, config.noise_mm)
        for name, enh in enhancers.items():
            cdir = workdir / "real_motion" / name / path.stem
            row = score(
                name, enh, static.keypoints, trial.keypoints, trial, name in registered, cdir
            )
            files = training[name]
            row["in_training"] = None if files is None else path.name in files
            row["seconds_of_motion"] = float(coords.times[-1])
            out[name]["files"][path.stem] = row
    for entry in out.values():
        rows = entry["files"]
        entry["all"] = summarize_rows(list(rows.values()))
        held = [r for r in rows.values() if r["in_training"] is False]
        entry["held_out"] = summarize_rows(held) if held else None
    return out


def table(result: dict[str, dict[str, Any]], files: Sequence[str]) -> list[str]:
    """Markdown: per file, each enhancer's mean / worst-DOF RMSE (deg); * = in its training."""
    names = list(result)
    lines = [
        "## Real motion (C3D), deg: mean / worst DOF (* in that enhancer's training data) (which)",
        "",
        "| file | " + " | ".join(names) + " |",
        "|---" * (len(names) + 1) + "|",
    ]
    for stem in (Path(f).stem for f in files):
        cells = []
        for n in names:
            r = result[n]["files"].get(stem, {})
            if "error" in r or not r:
                cells.append("failed")
                continue
            mark = "*" if r["in_training"] else ""
            cells.append(
                f"{r['rot_mean_deg']:.1f} / {r['rot_max_deg']:.1f}{mark} ({r['worst_dof']})"
            )
        lines.append(f"| {stem} | " + " | ".join(cells) + " |")
    alls = [result[n]["all"] for n in names]
    lines.append(
        "| all files | "
        + " | ".join(f"{a['rot_mean_deg']:.1f} / {a['rot_max_deg']:.1f}" for a in alls)
        + " |"
    )
    return lines
