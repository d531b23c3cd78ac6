"""`markerflow bench real`: the real Pose2Sim sample, from its videos, per enhancer.

The sample (`markerflow sample pose2sim-demo`: four hardware-synced 1080x1920 videos, 60 fps,
100 frames, Qualisys calibration, no static trial) goes through ``process`` on the whole rig
and on every camera pair (:mod:`benchmarks.consistency`), once per enhancer. The pose model (the
run config's ``pose.model``: ``auto`` or a registered model, e.g. ``blazepose-heavy``) runs
once, on the first enhancer's whole-rig run; every later run reads those 2D keypoints, since
they do not depend on the enhancer or on the other cameras.

Reported, with no ground truth (there is none for a real recording):

* ``pose.{CAM}``: the pose step's frames per second, the fraction of frames with a detected
  person, and the mean keypoint confidence on those frames;
* ``reprojection_px``: the whole rig's reprojection error (mean, p95), and per camera;
* ``pairs.{CAMS}.rmse_vs_all_deg``: each pair's mean RMSE over the 12 lower-body DOFs against
  the whole rig; ``disjoint.{A/B}.rmse_deg``: two pairs that share no camera, against each other;
* ``seconds``: per step of the whole-rig run;
* ``enhancers.{NAME}``: the same pairs/disjoint/seconds per enhancer, and ``real`` (issue
  "enhancer"): ``pairs_mean_rmse_deg`` and ``vs_v03_deg`` (the whole-rig kinematics against
  v0.3's), and ``vs_pose2sim_deg``: against Pose2Sim 0.10.49's own run (its triangulation,
  filtering, v0.3 augmentation, scaling and IK) on the same 2D keypoints, where a venv with
  Pose2Sim is given (``pose2sim_python``); ``pose2sim`` then holds its seconds and per-DOF
  RMSE, else why it was not run. The top-level ``pairs``/``disjoint``/``seconds`` are the
  default enhancer's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.consistency import (
    DOFS,
    ConsistencyConfig,
    kinematics_on_clock,
    label,
    rmse_deg,
    triangulated,
)
from benchmarks.consistency import run as run_consistency
from benchmarks.pose2sim_run import kinematics_on_frames, prepare_project, run_pose2sim
from pipeline.config import PoseChoice, RunConfig
from pipeline.io.atomic import write_json_atomic
from pipeline.pose.keypoint_files import read_keypoints_npz
from pipeline.report import TrialReport, read_report, step_entry
from pipeline.session import load_session
from pipeline.stage_configs import SyncConfig

V03 = "opencap-v0.3"
RIG_POSE = "rig-pose-session"


def _rig_dir(workdir: Path, cameras: Sequence[str]) -> Path:
    return workdir / label(cameras).replace("+", "_")


def _pose_stats(rig: Path, trial: str, report: TrialReport) -> dict[str, dict[str, Any]]:
    stats: dict[str, dict[str, Any]] = {}
    for camera, step in report.steps.pose.items():
        pose = read_keypoints_npz(rig / trial / "pose" / f"{camera}.npz")
        conf = np.nan_to_num(np.asarray(pose.keypoints)[..., 2])
        detected = conf.max(axis=-1) > 0
        seconds = report.seconds[step_entry("pose", camera)]
        stats[camera] = {
            "frames": int(conf.shape[0]),
            "fps": conf.shape[0] / seconds if seconds > 0 else None,
            "detected_fraction": float(detected.mean()) if detected.size else 0.0,
            "mean_confidence": float(conf[detected].mean()) if detected.any() else None,
            "layout": step.layout,
            "source": step.source,
        }
    return stats


def _per_enhancer(result: dict[str, Any], report: TrialReport) -> dict[str, Any]:
    pairs = {k: {"rmse_vs_all_deg": v["rmse_vs_all_deg"]} for k, v in result["pairs"].items()}
    means = [v["rmse_vs_all_deg"] for v in pairs.values() if v["rmse_vs_all_deg"] is not None]
    return {
        "pairs": pairs,
        "pairs_mean_rmse_deg": float(np.mean(means)) if means else None,
        "pairs_max_rmse_deg": float(np.max(means)) if means else None,
        "disjoint": {k: {"rmse_deg": v["rmse_deg"]} for k, v in result["disjoint"].items()},
        "seconds": dict(report.seconds),
        "status": report.status,
        "error": report.error,
    }


def run(
    session_dir: Path,
    workdir: Path,
    enhancers: Sequence[str],
    progress: Callable[[str], None] | None = None,
    pose2sim_python: Path | None = None,
    pose: PoseChoice | None = None,
) -> dict[str, Any]:
    """Every enhancer in ``enhancers`` (the first is the default, whose numbers are on top),
    on the 2D keypoints of ``pose`` (default: ``auto``); with ``pose2sim_python``, Pose2Sim
    too, on the whole rig's 2D keypoints."""
    session = load_session(session_dir)
    cameras = session.camera_names
    trial = next(t.name for t in session.trials if t.kind == "dynamic")
    source = Path(session_dir)
    pose = pose or PoseChoice()
    config = RunConfig(pose=pose, sync=SyncConfig(method=session.sync or "auto"))
    out: dict[str, Any] = {
        "session": str(session_dir),
        "cameras": list(cameras),
        "trial": trial,
        "pose_model": pose.model,
    }
    rigs: dict[str, tuple[Path, TrialReport]] = {}
    for i, name in enumerate(enhancers):
        work = workdir / name
        result = run_consistency(
            source,
            work,
            config=config,
            bench=ConsistencyConfig(sizes=(2,), enhancer=name),
            progress=None if progress is None else (lambda s, n=name: progress(f"{n}: {s}")),
        )
        rig = _rig_dir(work, cameras)
        report = read_report(rig / trial / "report.json")
        rigs[name] = (rig, report)
        if i == 0:
            tri = report.steps.triangulation
            out.update(
                default_enhancer=name,
                pose=_pose_stats(rig, trial, report),
                reprojection_px={
                    **(tri.reprojection_px.model_dump() if tri else {}),
                    "per_camera": tri.per_camera if tri else None,
                },
                sync_method=tri.sync_method if tri else None,
                subject_height=report.step("enhancement").get("subject_height"),
            )
            if (work / RIG_POSE / "session.json").is_file():
                source = work / RIG_POSE  # later enhancers reuse these 2D keypoints
        out.setdefault("enhancers", {})[name] = _per_enhancer(result, report)
    default = out["enhancers"][enhancers[0]]
    out.update(pairs=default["pairs"], disjoint=default["disjoint"], seconds=default["seconds"])
    _against_v03(out, rigs, trial)
    if pose2sim_python is None:
        out["pose2sim"] = {"skipped": "not run: give --pose2sim-python VENV/bin/python"}
    elif source == Path(session_dir):
        out["pose2sim"] = {"skipped": "the whole rig's run left no 2D keypoints to give it"}
    else:
        if progress is not None:
            progress("Pose2Sim on the same 2D keypoints")
        _against_pose2sim(out, rigs, trial, source, workdir / "pose2sim", pose2sim_python)
    return out


def _against_v03(
    out: dict[str, Any], rigs: dict[str, tuple[Path, TrialReport]], trial: str
) -> None:
    """Each enhancer's whole-rig kinematics against v0.3's (same keypoints, same clock)."""
    clocks = {}
    for name, (rig, report) in rigs.items():
        if report.status == "done":
            clocks[name] = kinematics_on_clock(rig, trial, report, {})
    for name, entry in out["enhancers"].items():
        vs = rmse_deg(clocks[name], clocks[V03]) if name in clocks and V03 in clocks else None
        entry["real"] = {
            "pairs_mean_rmse_deg": entry["pairs_mean_rmse_deg"],
            "vs_v03_deg": None if vs is None else vs["mean"],
            "vs_pose2sim_deg": None,  # set by _against_pose2sim where Pose2Sim runs
        }


def _against_pose2sim(
    out: dict[str, Any],
    rigs: dict[str, tuple[Path, TrialReport]],
    trial: str,
    pose_session: Path,
    project_dir: Path,
    python: Path,
) -> None:
    """Each enhancer's whole-rig kinematics against Pose2Sim's, frame by frame (the cameras
    are hardware-synced, so a frame is the same instant in every camera and in Pose2Sim)."""
    project = prepare_project(load_session(pose_session), project_dir, python)
    seconds = run_pose2sim(python, project)
    per_dof: dict[str, Any] = {}
    for name, (rig, report) in rigs.items():
        entry = out["enhancers"][name].setdefault("real", {})
        if report.status != "done":
            entry["vs_pose2sim_deg"] = None
            continue
        theirs = kinematics_on_frames(project, triangulated(report).fps, DOFS)
        vs = rmse_deg(kinematics_on_clock(rig, trial, report, {}), theirs)
        entry["vs_pose2sim_deg"] = vs["mean"]
        per_dof[name] = {"frames": vs["frames"], "per_dof": vs["per_dof"]}
    out["pose2sim"] = {"version": "0.10.49", "seconds": seconds, "vs_enhancers": per_dof}


def summary(result: dict[str, Any]) -> str:
    """Markdown tables: pose per camera, then pairs and disjoint splits per enhancer."""
    lines = [f"pose model: {result.get('pose_model', 'auto')}", ""]
    lines += ["| camera | pose fps | detected | mean confidence |", "|---|---|---|---|"]
    for cam, s in result["pose"].items():
        fps = "" if s["fps"] is None else f"{s['fps']:.1f}"
        conf = "" if s["mean_confidence"] is None else f"{s['mean_confidence']:.2f}"
        lines.append(f"| {cam} | {fps} | {s['detected_fraction']:.2f} | {conf} |")
    rp = result["reprojection_px"]
    lines += ["", f"reprojection px: mean {_fmt(rp.get('mean'))}, p95 {_fmt(rp.get('p95'))}", ""]
    names = list(result["enhancers"])
    lines += ["| RMSE (deg) | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    first = result["enhancers"][names[0]]
    for pair in first["pairs"]:
        cells = [_fmt(result["enhancers"][n]["pairs"][pair]["rmse_vs_all_deg"]) for n in names]
        lines.append(f"| pair {pair} vs all | " + " | ".join(cells) + " |")
    for split in first["disjoint"]:
        cells = [_fmt(result["enhancers"][n]["disjoint"][split]["rmse_deg"]) for n in names]
        lines.append(f"| disjoint {split} | " + " | ".join(cells) + " |")
    means = [_fmt(result["enhancers"][n]["pairs_mean_rmse_deg"]) for n in names]
    lines.append("| pairs, mean | " + " | ".join(means) + " |")
    vs = [_fmt(result["enhancers"][n].get("real", {}).get("vs_v03_deg")) for n in names]
    lines.append("| whole rig vs v0.3 | " + " | ".join(vs) + " |")
    p2s = [_fmt(result["enhancers"][n].get("real", {}).get("vs_pose2sim_deg")) for n in names]
    lines.append("| whole rig vs Pose2Sim | " + " | ".join(p2s) + " |")
    if "skipped" in result.get("pose2sim", {}):
        lines += ["", f"Pose2Sim: {result['pose2sim']['skipped']}"]
    return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.1f}"


def write_json(result: dict[str, Any], path: Path) -> None:
    write_json_atomic(path, result)
