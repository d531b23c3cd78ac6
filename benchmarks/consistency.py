"""`markerflow bench consistency SESSION_DIR`: how far each camera subset's kinematics are
from the whole rig's, with no ground truth.

``process`` runs once per camera subset of at least two cameras (each in its own output
folder under the work directory). For every subset and dynamic trial it reports the RMSE (deg)
of the 12 lower-body DOFs (:data:`DOFS`) against the all-camera result, on the frames both
have (matched through each run's sync offsets), and what the run saw: per-camera reprojection
error, frames flagged, left/right swaps, warnings, the sync method and offsets. ``disjoint``
compares two results that share no camera (for four cameras 12/34, 13/24, 14/23): agreement
there is not one view agreeing with itself.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import CameraSelection, RunConfig
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import read_mot
from pipeline.report import ReportError, TrialReport, TriangulationResult, read_report
from pipeline.run.process import process_session
from pipeline.session import Session, load_session
from pipeline.stage_configs import EnhancerConfig, SyncConfig

#: Pelvis tilt/list, hip flexion/adduction/rotation, knee and ankle angle, both sides.
DOFS: tuple[str, ...] = (
    "pelvis_tilt",
    "pelvis_list",
    *(f"{d}_{s}" for s in ("r", "l") for d in ("hip_flexion", "hip_adduction", "hip_rotation")),
    "knee_angle_r",
    "knee_angle_l",
    "ankle_angle_r",
    "ankle_angle_l",
)


@dataclass(frozen=True)
class ConsistencyConfig:
    #: Subset sizes to run (empty: every size from 2 to all cameras).
    sizes: tuple[int, ...] = ()
    enhancer: str | None = None


def label(cams: Sequence[str]) -> str:
    return "+".join(cams)


def subsets(cameras: Sequence[str], sizes: Sequence[int] = ()) -> list[tuple[str, ...]]:
    """Every subset of at least two cameras (in calibration order), the full rig last."""
    n = len(cameras)
    wanted = sorted(set(sizes) | {n}) if sizes else range(2, n + 1)
    return [c for k in wanted if 2 <= k <= n for c in combinations(cameras, k)]


def disjoint_splits(cameras: Sequence[str]) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """Splits of the rig into two groups of two cameras or more (the first camera in A)."""
    out = []
    rest = cameras[1:]
    for k in range(1, len(cameras) - 2):
        for extra in combinations(rest, k):
            a = (cameras[0], *extra)
            b = tuple(c for c in cameras if c not in a)
            if len(b) >= 2:
                out.append((a, b))
    return out


def triangulated(report: TrialReport) -> TriangulationResult:
    """The triangulation of a run that got past it (a done run's); ReportError if none."""
    if report.steps.triangulation is None:
        raise ReportError(f"trial {report.trial}'s report has no triangulation ({report.status})")
    return report.steps.triangulation


def kinematics_on_clock(out: Path, trial: str, report: TrialReport, offsets_all: dict):
    """A run's DOFs ``(T, 12)`` and the frame of each row on the all-camera clock: the row's
    frame in its first camera's recording, shifted by that camera's all-camera offset."""
    mot = read_mot(out / trial / "kinematics.mot")
    tri = triangulated(report)
    first_cam = next(iter(tri.first_frame))
    frames = np.round(mot.times * tri.fps).astype(int) + tri.first_frame[first_cam]
    frames -= int(offsets_all.get(first_cam, 0))
    values = np.stack([mot.column(d) for d in DOFS], axis=1)
    return frames, values


def rmse_deg(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> dict:
    """Per-DOF RMSE (deg) over the frames both runs solved, their mean, and the frame count."""
    common, ia, ib = np.intersect1d(a[0], b[0], return_indices=True)
    if common.size == 0:
        return {"mean": None, "frames": 0, "per_dof": {}}
    diff = a[1][ia] - b[1][ib]
    per = np.sqrt(np.nanmean(diff**2, axis=0))
    return {
        "mean": float(np.nanmean(per)),
        "frames": int(common.size),
        "per_dof": {d: float(v) for d, v in zip(DOFS, per, strict=True)},
    }


def _seen(report: TrialReport) -> dict[str, Any]:
    ik, scaling, unc = report.steps.ik, report.steps.scaling, report.steps.uncertainty
    return {
        "status": report.status,
        "error": report.error,
        **_triangulation_seen(report.steps.triangulation),
        "ik_marker_rms_mm": ik.marker_rms_mm.mean if ik else None,
        "scaled_on": scaling.scaled_on if scaling else None,
        "uncertainty": _stated(report),
        "trust_flags": [f.message for f in unc.flags] if unc else [],
    }


def _triangulation_seen(tri: TriangulationResult | None) -> dict[str, Any]:
    if tri is None:  # the run stopped before it
        nothing = ("frames", "sync_method", "reprojection_px", "per_camera", "threshold_px")
        counts = ("flagged_frames", "flagged_points", "interpolated_points")
        empty = {"sync_offsets": {}, "sync_status": {}, "swaps": {}, "warnings": []}
        return dict.fromkeys(nothing + counts) | empty
    return {
        "frames": tri.frames,
        "sync_method": tri.sync_method,
        "sync_offsets": {c: v.offset_frames for c, v in tri.sync.items()},
        "sync_status": {c: v.status for c, v in tri.sync.items()},
        "reprojection_px": tri.reprojection_px.model_dump(),
        "per_camera": tri.per_camera,
        "threshold_px": tri.threshold_px,
        "flagged_frames": tri.flagged_frames,
        "flagged_points": tri.flagged_points,
        "interpolated_points": tri.interpolated_points,
        "swaps": {c: v.frames for c, v in tri.left_right_swaps.items()},
        "warnings": tri.warnings,
    }


def _stated(report: TrialReport) -> dict[str, dict[str, float | None]]:
    """The run's stated interval per DOF of :data:`DOFS` (empty when it stated none)."""
    dofs = report.steps.uncertainty.dofs if report.steps.uncertainty else {}
    return {
        d: dofs[d].model_dump(include={"sigma_deg", "bound95_deg", "measured_deg"})
        for d in DOFS
        if d in dofs
    }


def interval_coverage(seen: dict[str, Any]) -> dict[str, Any] | None:
    """How many of a subset's DOFs have their distance to the whole rig's result inside the
    subset's own stated 95% bound (and 1-sigma): with no truth, the whole rig stands in."""
    stated = seen.get("uncertainty") or {}
    distance = (seen.get("rmse_vs_all_deg") or {}).get("per_dof", {})
    dofs = [d for d in DOFS if d in stated and d in distance]
    if not dofs:
        return None
    return {
        "dofs": len(dofs),
        "in_95": float(np.mean([distance[d] <= stated[d]["bound95_deg"] for d in dofs])),
        "in_1sigma": float(np.mean([distance[d] <= stated[d]["sigma_deg"] for d in dofs])),
        "mean_sigma_deg": float(np.mean([stated[d]["sigma_deg"] for d in dofs])),
    }


def _on_rig_pose(session_dir: Path, session: Session, rig_out: Path, into: Path) -> Session:
    """The session with each video trial's cameras read from the whole rig's pose outputs.

    A camera's 2D keypoints do not depend on which other cameras are processed, so the
    subsets reuse them instead of running the pose model again per subset.
    """
    if all(t.source_kind == "keypoints" for t in session.trials):
        return session
    doc = json.loads((Path(session_dir) / "session.json").read_text())
    if isinstance(doc.get("calibration"), str):
        doc["calibration"] = str((Path(session_dir) / doc["calibration"]).resolve())
    for trial in doc["trials"]:
        videos = trial.pop("videos", None)
        if videos is not None:
            pose = rig_out / trial["name"] / "pose"
            trial["keypoints"] = {cam: str((pose / f"{cam}.npz").resolve()) for cam in videos}
    into.mkdir(parents=True, exist_ok=True)
    (into / "session.json").write_text(json.dumps(doc, indent=2))
    return load_session(into)


def run(
    session_dir: Path,
    workdir: Path,
    config: RunConfig | None = None,
    bench: ConsistencyConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Process every subset of ``session_dir`` under ``workdir``; the benchmark's result."""
    bench = bench or ConsistencyConfig()
    session: Session = load_session(session_dir)
    config = config or RunConfig(sync=SyncConfig(method=session.sync or "auto"))
    if bench.enhancer:
        config = replace(config, enhancer=EnhancerConfig(model=bench.enhancer))
    cameras = session.camera_names
    dynamic = [t.name for t in session.trials if t.kind == "dynamic"]
    runs: dict[tuple[str, ...], dict[str, TrialReport]] = {}
    for cams in reversed(subsets(cameras, bench.sizes)):  # the full rig first
        if progress:
            progress(label(cams))
        out = workdir / label(cams).replace("+", "_")
        subset = replace(config, selection=CameraSelection(cams))
        runs[cams] = {t: read_report(r) for t, r in process_session(session, out, subset).items()}
        if cams == tuple(cameras):
            session = _on_rig_pose(session_dir, session, out, workdir / "rig-pose-session")
    everything = runs[tuple(cameras)]
    result: dict[str, Any] = {
        "session": str(session_dir),
        "cameras": list(cameras),
        "trials": dynamic,
        "dofs": list(DOFS),
        "sync_method": config.sync.method,
        "all": {t: _seen(everything[t]) for t in everything},
        "subsets": {},
        "pairs": {},
        "disjoint": {},
    }
    clocks: dict[tuple[str, ...], dict[str, Any]] = {}
    for cams, reports in runs.items():
        clocks[cams] = {}
        for t in dynamic:
            rep, ref = reports[t], everything[t]
            if rep.status == "done" and ref.status == "done":
                offsets_all = {c: v.offset_frames for c, v in triangulated(ref).sync.items()}
                out = workdir / label(cams).replace("+", "_")
                clocks[cams][t] = kinematics_on_clock(out, t, rep, offsets_all)
    base = clocks[tuple(cameras)]
    for cams, reports in runs.items():
        entry: dict[str, Any] = {"trials": {}}
        means = []
        for t in dynamic:
            seen = _seen(reports[t])
            if t in clocks[cams] and t in base:
                seen["rmse_vs_all_deg"] = rmse_deg(clocks[cams][t], base[t])
                if seen["rmse_vs_all_deg"]["mean"] is not None:
                    means.append(seen["rmse_vs_all_deg"]["mean"])
                if cams != tuple(cameras):
                    seen["interval_coverage"] = interval_coverage(seen)
            entry["trials"][t] = seen
        entry["rmse_vs_all_deg"] = float(np.mean(means)) if means else None
        result["subsets"][label(cams)] = entry
        if len(cams) == 2:
            result["pairs"][label(cams)] = entry
    for a, b in disjoint_splits(cameras):
        if a not in clocks or b not in clocks:
            continue
        per_trial = {
            t: rmse_deg(clocks[a][t], clocks[b][t])
            for t in dynamic
            if t in clocks[a] and t in clocks[b]
        }
        vals = [v["mean"] for v in per_trial.values() if v["mean"] is not None]
        result["disjoint"][f"{label(a)}/{label(b)}"] = {
            "rmse_deg": float(np.mean(vals)) if vals else None,
            "trials": per_trial,
        }
    return result


def summary(result: dict[str, Any]) -> str:
    """A markdown table: per subset, RMSE vs all, frames, flags, swaps, worst camera."""
    lines = [
        "| cameras | RMSE vs all (deg) | frames | flagged frames | swaps | reproj px | warnings |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in result["subsets"].items():
        for t, seen in entry["trials"].items():
            rmse = seen.get("rmse_vs_all_deg", {}).get("mean")
            swaps = ", ".join(f"{c} {n}" for c, n in (seen["swaps"] or {}).items() if n)
            reproj = (seen["reprojection_px"] or {}).get("mean")
            lines.append(
                f"| {name} ({t}) | {'' if rmse is None else f'{rmse:.1f}'} | {seen['frames']} "
                f"| {seen['flagged_frames']} | {swaps or '-'} "
                f"| {'' if reproj is None else f'{reproj:.1f}'} "
                f"| {'; '.join(seen['warnings']) or (seen['error'] or '-')} |"
            )
    for name, d in result["disjoint"].items():
        rmse = d["rmse_deg"]
        lines.append(f"| disjoint {name} | {'' if rmse is None else f'{rmse:.1f}'} | | | | | |")
    return "\n".join([*lines, "", *interval_table(result)])


def interval_table(result: dict[str, Any]) -> list[str]:
    """Per subset: its mean stated 1-sigma and how many DOFs' distance to the whole rig lies
    inside its own intervals; then per DOF, each subset's distance against its 95% bound."""
    rig = "+".join(result["cameras"])
    lines = [
        "| cameras | mean 1-sigma (deg) | DOFs within 95% bound | within 1-sigma | flags |",
        "|---|---|---|---|---|",
    ]
    per_dof = [
        "| DOF | " + " | ".join(result["subsets"]) + " |",
        "|---" * (len(result["subsets"]) + 1) + "|",
    ]
    rows: dict[str, list[str]] = {d: [] for d in result["dofs"]}
    for name, entry in result["subsets"].items():
        for t, seen in entry["trials"].items():
            stated = seen.get("uncertainty") or {}
            cov = seen.get("interval_coverage")
            sigma = np.mean([v["sigma_deg"] for v in stated.values()]) if stated else None
            in_95 = "" if cov is None else f"{100 * cov['in_95']:.0f}%"
            in_68 = "" if cov is None else f"{100 * cov['in_1sigma']:.0f}%"
            lines.append(
                f"| {name} ({t}) | {'' if sigma is None else f'{sigma:.1f}'} "
                f"| {'rig' if name == rig else in_95} | {in_68} "
                f"| {len(seen.get('trust_flags') or [])} |"
            )
            distance = (seen.get("rmse_vs_all_deg") or {}).get("per_dof", {})
            for d in rows:
                if d in stated:
                    dist = distance.get(d)
                    cell = f"±{stated[d]['bound95_deg']:.1f}"
                    rows[d].append(cell if name == rig or dist is None else f"{dist:.1f} / {cell}")
                else:
                    rows[d].append("")
    per_dof += [f"| {d} | " + " | ".join(v) + " |" for d, v in rows.items()]
    note = "per DOF: distance to the whole rig / the subset's own 95% bound (deg)"
    return [*lines, "", note, *per_dof]


def write_json(result: dict[str, Any], path: Path) -> None:
    write_json_atomic(path, result)
