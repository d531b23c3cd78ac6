"""`markerflow bench pipeline`: a synthetic session rendered to video, processed end to end
with the stub detector, against the ground truth.

Reports sync offsets found vs true (dynamic trials: a still static trial has no observable
offset), 3D keypoint RMSE (mm), joint-angle RMSE with the accuracy benchmark's metrics, and
seconds and frames per second of each step.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.consistency import triangulated
from pipeline.config import PoseChoice, RunConfig
from pipeline.io.mot import read_mot
from pipeline.io.trc import read_trc
from pipeline.metrics import kinematic_error
from pipeline.report import TrialReport, read_report
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.synthetic.seeds import PIPELINE_BENCH_SEED
from pipeline.synthetic.sessions import SessionConfig, truth_kinematics, write_session


@dataclass(frozen=True)
class PipelineBenchConfig:
    quick: bool = False
    seed: int = PIPELINE_BENCH_SEED
    #: Overrides of the presets (tests use a smaller session).
    motions: tuple[str, ...] = ()
    duration_s: float | None = None
    resolution: tuple[int, int] = (1280, 720)

    def session(self) -> SessionConfig:
        default = ("static", "squat") if self.quick else ("static", "walk", "squat")
        return SessionConfig(
            motions=self.motions or default,
            seed=self.seed,
            duration_s=self.duration_s or (3.0 if self.quick else 4.0),
            resolution=self.resolution,
        )


def _truth_on(trial_truth: Path, first_frame: int, n_frames: int) -> np.ndarray:
    kp = read_trc(trial_truth / "keypoints.trc")
    return kp.positions[first_frame : first_frame + n_frames]


def _trial_metrics(root: Path, out: Path, name: str, report: TrialReport) -> dict[str, Any]:
    tri = triangulated(report)
    sync = report.step("triangulation")["sync"]  # with `still`, a field the schema does not type
    first = tri.first_frame["cam0"]  # cam0 frame i shows truth frame i
    est = read_trc(out / name / "keypoints.trc")
    truth_pos = _truth_on(root / "truth" / name, first, est.n_frames)
    err = np.linalg.norm(est.positions - truth_pos, axis=2)
    offsets = json.loads((root / "truth" / name / "offsets.json").read_text())["offsets_frames"]
    result: dict[str, Any] = {
        "sync": {
            cam: {
                "true_offset_frames": offsets[cam],
                "found_offset_frames": tri.sync[cam].offset_frames,
                "still": sync[cam]["still"],
            }
            for cam in offsets
        },
        "keypoints_3d_rmse_mm": float(1000 * np.sqrt(np.nanmean(err**2))),
    }
    if report.kind == "dynamic":
        truth = truth_kinematics(root / "truth" / name, first)
        result["kinematics"] = kinematic_error(truth, read_mot(out / name / "kinematics.mot"))
    return result


def run(config: PipelineBenchConfig, workdir: Path | None = None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="markerflow-bench-pipeline-") as tmp:
        root = Path(workdir or tmp) / "session"
        write_session(root, config.session())
        session = load_session(root)
        out = root / "output"
        docs = process_session(session, out, RunConfig(pose=PoseChoice("stub")))
        reports = {n: read_report(r) for n, r in docs.items()}
        failed = {n: r.error for n, r in reports.items() if r.status != "done"}
        if failed:
            raise RuntimeError(f"pipeline failed on {failed}")
        trials = {n: _trial_metrics(root, out, n, r) for n, r in reports.items()}
    dynamic = [t for t in trials.values() if "kinematics" in t]
    sync = {
        f"{n}:{cam}": v
        for n, t in trials.items()
        if n != session.static_trial.name
        for cam, v in t["sync"].items()
    }
    steps: dict[str, dict[str, float]] = {}
    for r in reports.values():
        frames = triangulated(r).frames
        for step, sec in r.seconds.items():
            key = step.split(":")[0]
            s = steps.setdefault(key, {"seconds": 0.0, "frames": 0})
            s["seconds"] += sec
            s["frames"] += frames
    return {
        "sync": sync,
        "keypoints_3d_rmse_mm": float(
            np.mean([t["keypoints_3d_rmse_mm"] for t in trials.values()])
        ),
        "kinematics": {
            "rot_mean_deg": float(np.mean([t["kinematics"].rot_mean_deg for t in dynamic])),
            "rot_max_deg": float(np.max([t["kinematics"].rot_max_deg for t in dynamic])),
            "trans_mean_mm": float(np.mean([t["kinematics"].trans_mean_mm for t in dynamic])),
        },
        "steps": {
            k: {"seconds": v["seconds"], "fps": v["frames"] / v["seconds"]}
            for k, v in steps.items()
        },
        "trials": {
            n: {
                "keypoints_3d_rmse_mm": t["keypoints_3d_rmse_mm"],
                **({"kinematics": t["kinematics"].summary()} if "kinematics" in t else {}),
            }
            for n, t in trials.items()
        },
        "config": {
            "quick": config.quick,
            "seed": config.seed,
            "motions": list(config.session().motions),
        },
    }


def summary(result: dict[str, Any]) -> str:
    lines = ["| check | found | target |", "|---|---|---|"]
    for key, v in result["sync"].items():
        ok = "exact" if v["found_offset_frames"] == v["true_offset_frames"] else "MISS"
        lines.append(
            f"| sync {key} | {v['found_offset_frames']:+d} (true "
            f"{v['true_offset_frames']:+d}, {ok}) | exact |"
        )
    lines.append(f"| 3D keypoint RMSE | {result['keypoints_3d_rmse_mm']:.1f} mm | < 10 mm |")
    k = result["kinematics"]
    lines.append(
        f"| joint angles, rot mean / max | {k['rot_mean_deg']:.2f}° / "
        f"{k['rot_max_deg']:.2f}° | mean < 5° |"
    )
    lines.append(f"| pelvis translation mean | {k['trans_mean_mm']:.1f} mm | |")
    lines += ["", "| step | seconds | frames/s |", "|---|---|---|"]
    for step, v in result["steps"].items():
        lines.append(f"| {step} | {v['seconds']:.2f} | {v['fps']:.0f} |")
    return "\n".join(lines)
