"""`markerflow process SESSION_DIR [-o OUT]`: the whole pipeline, from video to kinematics."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich import box
from rich.console import Console
from rich.table import Table

from pipeline.config import RunConfig, default_of, help_text
from pipeline.parallel import default_workers
from pipeline.stage_configs import SyncMethod
from services.cli.errors import friendly
from services.cli.progress import step_progress

if TYPE_CHECKING:  # building the report's models costs `process --help` 30 ms
    from pipeline.report import TrialReport, TriangulationResult, UncertaintyResult

console = Console()
#: The run-config section each option sets (an option given overrides a --config file's).
OPTION_SECTIONS = {
    "pose": "pose",
    "selection": "cameras",
    "sync": "sync",
    "filter": "cutoff_hz",
    "enhancer": "enhancer",
    "calibration": "refine_calibration",
    "dynamics": "dynamics",
}


@friendly
def process(
    ctx: typer.Context,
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
    refine_calibration: Annotated[
        str, typer.Option(help=help_text("calibration.refine"))
    ] = default_of("calibration.refine"),
    dynamics: Annotated[str, typer.Option(help=help_text("dynamics.mode"))] = default_of(
        "dynamics.mode"
    ),
    config_file: Annotated[
        Path | None,
        typer.Option(
            "--config",
            help="A run-config JSON file (docs/configuration.md): every setting, the options "
            "above taking precedence.",
        ),
    ] = None,
) -> None:
    """Pose -> sync -> triangulation -> filtering -> enhancement -> scaling -> IK, per trial."""
    from pipeline.run.process import process_session  # heavy: only when it runs
    from pipeline.session import load_session

    session = load_session(session_dir)
    out = output or session.root / "output"
    flags = {
        "pose": {"model": pose},
        "selection": {"cameras": [c.strip() for c in cameras.split(",") if c.strip()]},
        "sync": {"method": session.sync_method(sync)},
        "filter": {"cutoff_hz": cutoff_hz},
        "enhancer": {"model": enhancer},
        "calibration": {"refine": refine_calibration},
        "dynamics": {"mode": dynamics},
    }
    given = {
        section for section, option in OPTION_SECTIONS.items() if _from_command_line(ctx, option)
    }
    doc = merged(config_document(config_file), flags, given)
    config = replace(RunConfig.from_dict(doc), ik_workers=ik_workers)
    n_cams = len(config.selection.cameras or session.camera_names)
    total = planned_steps(session, n_cams, config)
    with step_progress() as bar:
        task = bar.add_task("process", total=total)

        def advance(trial: str, step: str) -> None:
            bar.update(task, description=f"{trial}: {step}")
            bar.advance(task)

        reports = trial_reports(process_session(session, out, config, progress=advance))
        bar.update(task, completed=total, description="process")
    console.print(summary_table(reports))
    for name, r in reports.items():
        if r.status != "done":
            console.print(
                f"[red]{name}[/] failed at {r.failed_step}: {r.error_type}: {r.error}",
                soft_wrap=True,
            )
        for flag in r.steps.uncertainty.flags if r.steps.uncertainty else []:
            console.print(f"[yellow]{name}[/] flagged: {flag.message}", soft_wrap=True)
        if r.steps.dynamics is not None:
            console.print(dynamics_line(name, r.steps.dynamics), soft_wrap=True)
    console.print(
        f"results in {out}/ (per trial: keypoints.trc, markers.trc, markers.c3d, "
        f"kinematics.mot, report.json; scaled model in {out}/model/)"
    )
    if any(r.status != "done" for r in reports.values()):
        raise typer.Exit(code=1)


def dynamics_line(name: str, d: Any) -> str:
    peaks = d.peak_vertical_grf_pct_bw
    return (
        f"{name} dynamics: {d.status} in {d.iterations} iterations ({d.solve_s:.0f} s), "
        f"{d.window_s[0]:.2f}-{d.window_s[1]:.2f} s; peak vertical GRF right "
        f"{peaks.get('r', float('nan')):.0f}, left {peaks.get('l', float('nan')):.0f} %BW "
        "(dynamics.json, dynamics_grf.mot/.xml, dynamics_moments.sto, dynamics_id.sto)"
    )


def config_document(path: Path | None) -> dict[str, Any]:
    """The ``--config`` file's document ({} without one); ConfigError naming the file."""
    import json

    from pipeline.errors import ConfigError

    if path is None:
        return {}
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError("--config", f"cannot read {path} as JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise ConfigError("--config", f"{path} must hold a JSON object of sections")
    return doc


def _from_command_line(ctx: typer.Context, option: str) -> bool:
    # By name: typer may carry its own copy of click's ParameterSource enum.
    source = ctx.get_parameter_source(option)
    return source is not None and source.name == "COMMANDLINE"


def merged(
    doc: dict[str, Any], flags: dict[str, dict[str, Any]], given: set[str]
) -> dict[str, Any]:
    """The ``--config`` document with the options on top: without a file every option, with
    one only those ``given`` on the command line (by section) and the session's sync method
    where the file sets none."""
    if not doc:
        return flags
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in doc.items()}
    for section, values in flags.items():
        current = out.setdefault(section, {})
        if not isinstance(current, dict):
            continue  # RunConfig.from_dict says what is wrong with the file's section
        if section in given or (section == "sync" and "method" not in current):
            current.update(values)
    return out


def planned_steps(session: Any, n_cameras: int, config: Any) -> int:
    """How many steps `process_session` reports for the session (pipeline.run.steps' table: a
    per-camera step once per camera; with no static trial, the once-per-session steps once)."""
    from pipeline.run.steps import role, steps_for

    self_scaling = session.static_trial is None
    per_trial = [
        step
        for trial in session.trials
        for step in steps_for(role(trial.kind, self_scaling), config)
        if not (self_scaling and step.per_session)
    ]
    once = (
        {s.name for s in steps_for("self_scaling", config) if s.per_session}
        if self_scaling
        else set()
    )
    return sum(n_cameras if s.per_camera else 1 for s in per_trial) + len(once)


def trial_reports(docs: dict[str, dict[str, Any]]) -> dict[str, TrialReport]:
    """`process_session`'s reports, read through the report schema; ReportError naming the
    trial and the field that does not fit."""
    from pipeline.report import ReportError, read_report

    reports = {}
    for name, doc in docs.items():
        try:
            reports[name] = read_report(doc)
        except ReportError as exc:
            raise ReportError(f"trial {name}: {exc}") from None
    return reports


def sync_cell(triangulation: TriangulationResult | None) -> str:
    """The sync offsets as one short cell: only the cameras moved, e.g. ``cam03 +2``."""
    if triangulation is None:
        return ""
    offsets = {c: v.offset_frames for c, v in triangulation.sync.items()}
    if not offsets:
        return ""
    if triangulation.sync_method == "none":
        return "off"  # hardware-synced: nothing was searched
    moved = [f"{c} {o:+d}" for c, o in offsets.items() if o]
    return ", ".join(moved) or "all 0"


def trust_cell(uncertainty: UncertaintyResult | None) -> str:
    """The trial's mean stated 1-sigma over its DOFs, ``!`` after it when a flag was raised
    (the flags are printed after the table)."""
    if uncertainty is None:
        return ""
    stated = [v.sigma_deg for v in uncertainty.dofs.values() if v.sigma_deg is not None]
    if not stated:
        return ""
    return f"{sum(stated) / len(stated):.1f}{'!' if uncertainty.flags else ''}"


def summary_table(reports: dict[str, TrialReport]) -> Table:
    """One row per trial, short enough for an 80-column terminal: no vertical rules, and
    only the trial name and the sync cell may wrap (a failed trial's step and error are
    printed after the table)."""
    headers = ("trial", "kind", "status", "frames", "sync", "reproj px", "IK mm", "±1σ°", "s")
    rows = []
    for name, r in reports.items():
        tri, ik = r.steps.triangulation, r.steps.ik
        reproj = tri.reprojection_px.mean if tri else None
        rows.append(
            (
                name,
                r.kind,
                r.status,
                str(tri.frames) if tri else "",
                sync_cell(tri),
                f"{reproj:.2f}" if reproj is not None else "",
                f"{ik.marker_rms_mm.mean:.1f}" if ik else "",
                trust_cell(r.steps.uncertainty),
                f"{sum(r.seconds.values()):.1f}",
            )
        )
    table = Table(box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, collapse_padding=True)
    for i, header in enumerate(headers):
        widest = max([len(row[i]) for row in rows] + [len(w) for w in header.split()])
        if header in ("trial", "sync"):  # shrink these first; a long name folds, not cut
            table.add_column(header, overflow="fold", min_width=min(widest, 12))
        else:
            table.add_column(header, no_wrap=True, min_width=widest)
    for row in rows:
        table.add_row(*row)
    return table
