"""The real-video part of `markerflow demo --service`: Pose2Sim's Demo_SinglePerson (four
1080x1920 videos, a Qualisys calibration, no static trial, height "auto") uploaded over REST,
processed by the queued worker with the real pose model, and its result printed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from pipeline.report import TrialReport, read_report
from services.cli.errors import stderr
from services.cli.session_upload import process_uploaded, upload_session_folder
from services.client import Client

JSON = dict[str, Any]
#: The server's default pose is the stub (for the synthetic session); real video needs this.
REAL_POSE = "auto"
#: The DOFs shown on the ±1σ line, where the run has them (the rest are in the run's `trust`).
SHOWN_DOFS = (
    "hip_flexion_r",
    "knee_angle_r",
    "ankle_angle_r",
    "hip_flexion_l",
    "knee_angle_l",
    "ankle_angle_l",
)
RUN_TIMEOUT_S = 900.0


class SampleRunError(RuntimeError):
    """The real sample's run failed; the message names the trial, run and error."""


def _row(label: str, value: str) -> str:
    return f"  {label:<13}{value}"


def sample_summary(run: JSON, report: TrialReport) -> list[str]:
    """The lines printed for a finished run of the sample: frames, cameras, reprojection,
    IK marker error, and the run's trust (verdict, flags, a few DOFs' ±1σ)."""
    tri, ik = report.steps.triangulation, report.steps.ik
    cameras = run["settings"]["selection"]["cameras"]
    reproj = tri.reprojection_px.mean if tri else None
    height = report.step("enhancement").get("subject_height")  # not typed: read as written
    frames = f"{tri.frames} at {tri.fps:g} fps" if tri else "? at ? fps"
    sync = tri.sync_method if tri else "?"
    lines = [
        _row("frames", f"{frames} (pose {pose_model(run, report)}, sync {sync})"),
        _row("cameras", f"{len(cameras)}: {', '.join(cameras)}"),
        _row("reprojection", f"{reproj:.2f} px mean" if reproj is not None else "?"),
    ]
    if ik:
        rms = ik.marker_rms_mm
        lines.append(_row("IK markers", f"{rms.mean:.1f} mm RMS mean, {rms.max:.1f} worst"))
    if isinstance(height, dict) and height.get("height_m"):
        lines.append(_row("height", f"{height['height_m']:.2f} m (estimated from the keypoints)"))
    lines.extend(trust_lines(run.get("trust")))
    return lines


def pose_model(run: JSON, report: TrialReport) -> str:
    """The pose model the run used: its pose steps' source (``blazepose-full@0.10.14 (...)``)
    without the note, else the run's setting."""
    sources = [p.source for p in report.steps.pose.values() if p.source]
    return sources[0].split(" (")[0] if sources else run["settings"]["pose"]["model"]


def trust_lines(trust: JSON | None) -> list[str]:
    """The trust verdict, each flag's message, and a compact ±1σ line of a few DOFs."""
    if not trust:
        return [_row("trust", "none (the uncertainty step did not run)")]
    verdict = "FLAGGED" if trust["flagged"] else "not flagged"
    poorly = trust.get("poorly_observed") or []
    listing = (
        f"{len(poorly)} poorly observed ({', '.join(poorly)})" if poorly else "none poorly observed"
    )
    n_dofs = len(trust.get("dofs", {}))
    lines = [_row("trust", f"{verdict}; {n_dofs} DOFs, {listing}")]
    lines.extend(_row("flag", flag["message"]) for flag in trust.get("flags", []))
    dofs = trust.get("dofs", {})
    shown = [d for d in SHOWN_DOFS if d in dofs] or sorted(dofs)[:6]
    if shown:
        cells = [f"{d} {dofs[d]['sigma_deg']:.1f}" for d in shown]
        lines.append(_row("±1σ deg", ", ".join(cells)))
    return lines


@dataclass(frozen=True)
class SampleResult:
    session_id: int
    #: the finished runs (GET /api/v1/runs/{id}), one per trial
    runs: list[JSON]


def run_sample(api: Client, data_dir: Path) -> SampleResult:
    """Build (once), upload and process the real sample, and print its result."""
    from services.cli.sample_cmd import sample_session

    root = sample_session(data_dir)
    t0 = time.monotonic()
    uploaded = upload_session_folder(api, root, "pose2sim-demo")
    overrides = uploaded.overrides(pose={"model": REAL_POSE})
    n_cams = len(uploaded.session.cameras)
    stderr.print(
        f"real video: uploaded session {uploaded.session_id} ({n_cams} videos of Pose2Sim's "
        f"Demo_SinglePerson); processing with pose {REAL_POSE!r} ..."
    )
    runs = []
    for queued in process_uploaded(api, uploaded, overrides):
        run = api.wait_run(queued["id"], timeout_s=RUN_TIMEOUT_S)
        spec = uploaded.trials[run["trial_id"]]
        if run["status"] != "done":
            raise SampleRunError(
                f"real sample, trial {spec.name}: run {run['id']} failed: {run['error_message']}"
            )
        files = api.download_run(run["id"], data_dir / "results" / f"sample_{run['id']}")
        report = read_report(files["report_json"])
        typer.echo(
            f"Real video: Pose2Sim Demo_SinglePerson, trial {spec.name} "
            f"(run {run['id']}, {time.monotonic() - t0:.0f} s)"
        )
        for line in sample_summary(run, report):
            typer.echo(line)
        runs.append(run)
    return SampleResult(uploaded.session_id, runs)
