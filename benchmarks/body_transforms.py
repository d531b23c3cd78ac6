"""What the skeleton's data costs a run: body transforms (pipeline.opensim.body_transforms)
against the IK they follow, and the bytes they add; and the bone meshes' one-time cost.

Input: a processed trial (``--trial-dir``: its ``kinematics.mot``, its ``report.json`` for the
IK step's time, and the session's ``model/scaled_lstm.osim`` unless ``--model``), else a
synthetic one: the generic model scaled by 1.08, ``--frames`` (100) of a walking-like motion
(benchmarks.ik_speed), IK solved as the ik step does (pipeline.opensim.ik_chunks, 1 core).
Transforms are timed ``--repeats`` times (median; the first includes OpenSim's model load).

Reported: ``ik_s``, ``transforms_s`` (computing and writing ``kinematics_bodies.json``),
``transforms_over_ik``, ``transforms_bytes``; and for the meshes, computed at fetch time once
per install and served cached, ``geometry_bytes`` (the installed GLBs) and ``geometry_convert_s``
(converting every VTP again, in memory). Per run the meshes add no bytes and no time.

Run: ``python -m benchmarks.body_transforms [--frames 100] [--trial-dir DIR]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.ik_speed import HEIGHT_M, SCALE, truth_markers, truth_motion
from models.registry import load_registry
from pipeline.io.mot import read_mot
from pipeline.opensim.body_transforms import BODIES_FILE, body_transforms, write_body_transforms
from pipeline.opensim.geometry import GEOMETRY_MODEL, glb_bytes, read_vtp
from pipeline.opensim.ik_chunks import run_ik_chunked
from pipeline.opensim.scaling import scale_model
from pipeline.report import ReportError, read_report
from pipeline.trajectories import Coordinates


def _time_transforms(
    model: Path, coords: Coordinates, rate_hz: float, out: Path, repeats: int
) -> tuple[float, int]:
    seconds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        path = write_body_transforms(
            out / BODIES_FILE, body_transforms(model, coords, out / "bodies.log"), rate_hz
        )
        seconds.append(time.perf_counter() - t0)
    return statistics.median(seconds), path.stat().st_size


def _geometry() -> dict[str, float]:
    entry = load_registry().get(GEOMETRY_MODEL, kind="geometry")
    t0 = time.perf_counter()
    for f in entry.files:
        glb_bytes(read_vtp(entry.file(f.path)), Path(f.path).stem)
    return {
        "geometry_files": len(entry.converted),
        "geometry_bytes": sum((entry.directory() / f.path).stat().st_size for f in entry.converted),
        "geometry_convert_s": time.perf_counter() - t0,
    }


def synthetic(frames: int, repeats: int, out: Path) -> dict[str, Any]:
    still = Coordinates(("pelvis_ty",), np.full((61, 1), 0.94 * SCALE), np.arange(61) / 60.0)
    scaled = scale_model(truth_markers(still), HEIGHT_M, 75.0, out, "lstm")
    trial = truth_markers(truth_motion(frames))
    t0 = time.perf_counter()
    ik = run_ik_chunked(scaled.model_path, trial, out, name="kinematics", workers=1).result
    ik_s = time.perf_counter() - t0
    transforms_s, size = _time_transforms(
        scaled.model_path, ik.coordinates, trial.rate_hz, out, repeats
    )
    return {
        "input": f"synthetic, {frames} frames",
        "frames": frames,
        "ik_s": ik_s,
        "transforms_s": transforms_s,
        "transforms_bytes": size,
    }


def processed(trial_dir: Path, model: Path | None, repeats: int, out: Path) -> dict[str, Any]:
    report = read_report(trial_dir / "report.json")
    ik = report.step("ik")  # its timings are fields the schema does not type
    if not ik:
        raise ReportError(f"{trial_dir}: the trial has no IK step ({report.status})")
    coords = read_mot(trial_dir / "kinematics.mot")
    model = model or trial_dir.parent / "model" / "scaled_lstm.osim"
    rate_hz = 1.0 / float(np.median(np.diff(coords.times)))
    transforms_s, size = _time_transforms(model, coords, rate_hz, out, repeats)
    # the step's IK alone: its time less what it spent on transforms, if it made them
    ik_s = ik.get("ik_solve_s") or report.seconds["ik"] - ik.get("body_transforms_s", 0.0)
    return {
        "input": str(trial_dir),
        "frames": len(coords.times),
        "ik_s": ik_s,
        "transforms_s": transforms_s,
        "transforms_bytes": size,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--trial-dir", type=Path, default=None)
    parser.add_argument("--model", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if args.trial_dir:
            row = processed(args.trial_dir, args.model, args.repeats, Path(tmp))
        else:
            row = synthetic(args.frames, args.repeats, Path(tmp))
    row["transforms_over_ik"] = row["transforms_s"] / row["ik_s"]
    row.update(_geometry())
    print(json.dumps(row, indent=2))


if __name__ == "__main__":
    main()
