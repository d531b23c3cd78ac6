"""`markerflow process SESSION_DIR [-o OUT]`: the whole pipeline, from video to kinematics."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from pipeline.config import RunConfig, default_of, help_text
from pipeline.parallel import default_workers
from pipeline.process import process_session
from pipeline.session import load_session
from pipeline.stage_configs import SyncMethod
from services.cli.errors import friendly
from services.cli.progress import step_progress

console = Console()


@friendly
def process(
    session_dir: Annotated[Path, typer.Argument(help="Directory holding session.json.")],
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Default: SESSION/output")
    ] = None,
    pose: Annotated[str, typer.Option(help=help_text("pose.model"))] = default_of("pose.model"),
    enhancer: Annotated[str, typer.Option(help=help_text("enhancer.model"))] = default_of(
        "enhancer.model"
    ),
    cutoff_hz: Annotated[float, typer.Option(help=help_text("filter.cutoff_hz"))] = default_of(
        "filter.cutoff_hz"
    ),
    cameras: Annotated[
        str, typer.Option(help="Comma-separated subset of the calibration's cameras.")
    ] = "",
    sync: Annotated[
        SyncMethod | None,
        typer.Option(help="auto | none (hardware-synced) | reprojection; default: session.json's"),
    ] = None,
    ik_workers: Annotated[
        int, typer.Option(min=1, help="Processes for IK and for trials side by side.")
    ] = default_workers(),
) -> None:
    """Pose -> sync -> triangulation -> filtering -> enhancement -> scaling -> IK, per trial."""
    session = load_session(session_dir)
    out = output or session.root / "output"
    doc = {
        "pose": {"model": pose},
        "selection": {"cameras": [c.strip() for c in cameras.split(",") if c.strip()]},
        "sync": {"method": session.sync_method(sync)},
        "filter": {"cutoff_hz": cutoff_hz},
        "enhancer": {"model": enhancer},
    }
    config = replace(RunConfig.from_dict(doc), ik_workers=ik_workers)
    n_cams = len(config.selection.cameras or session.camera_names)
    steps_per_trial = n_cams + 3
    with step_progress() as bar:
        task = bar.add_task("process", total=steps_per_trial * len(session.trials))

        def advance(trial: str, step: str) -> None:
            bar.update(task, description=f"{trial}: {step}")
            bar.advance(task)

        reports = process_session(session, out, config, progress=advance)
        bar.update(task, completed=steps_per_trial * len(session.trials), description="process")
    table = Table(
        "trial", "kind", "status", "frames", "sync offsets", "reproj px", "IK RMS mm", "seconds"
    )
    for name, r in reports.items():
        tri = r["steps"].get("triangulation", {})
        ik = r["steps"].get("ik", {})
        offsets = ", ".join(f"{c} {v['offset_frames']:+d}" for c, v in tri.get("sync", {}).items())
        reproj = tri.get("reprojection_px", {}).get("mean")
        status = r["status"] if r["status"] == "done" else f"failed at {r['failed_step']}"
        table.add_row(
            name,
            r["kind"],
            status,
            str(tri.get("frames", "")),
            offsets,
            f"{reproj:.2f}" if reproj is not None else "",
            f"{ik['marker_rms_mm']['mean']:.1f}" if ik else "",
            f"{sum(r['seconds'].values()):.1f}",
        )
    console.print(table)
    for name, r in reports.items():
        if r["status"] != "done":
            console.print(f"[red]{name}[/]: {r['error_type']}: {r['error']}", soft_wrap=True)
    console.print(
        f"results in {out}/ (per trial: keypoints.trc, markers.trc, kinematics.mot, "
        f"report.json; scaled model in {out}/model/)"
    )
    if any(r["status"] != "done" for r in reports.values()):
        raise typer.Exit(code=1)
