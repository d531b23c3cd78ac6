"""`markerflow kinematics --trial TRIAL.trc [--static STATIC.trc] --height H --mass M -o DIR`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pipeline.opensim.markersets import MARKERSETS
from services.cli.errors import friendly

console = Console(highlight=False, soft_wrap=True)


def _trials(
    paths: list[Path] | None, static: Path | None, trial: Path | None
) -> tuple[Path | None, Path]:
    """(static or None, trial) from --static/--trial or the positional forms, ``TRIAL`` and
    the older ``STATIC TRIAL``."""
    paths = paths or []
    if len(paths) > 2:
        raise typer.BadParameter(
            "give at most two files: [STATIC.trc] TRIAL.trc", param_hint="PATHS"
        )
    if paths and trial is not None:
        raise typer.BadParameter(
            "give the trial either as an argument or as --trial, not both", param_hint="--trial"
        )
    if len(paths) == 2:
        if static is not None:
            raise typer.BadParameter(
                "two arguments are STATIC TRIAL; with --static give only the trial",
                param_hint="--static",
            )
        return paths[0], paths[1]
    trial = trial or (paths[0] if paths else None)
    if trial is None:
        raise typer.BadParameter("which trial? add --trial TRIAL.trc", param_hint="--trial")
    return static, trial


@friendly
def kinematics(
    height: Annotated[float, typer.Option(help="Subject height in metres.")],
    mass: Annotated[float, typer.Option(help="Subject mass in kilograms.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")],
    paths: Annotated[
        list[Path] | None,
        typer.Argument(
            help="TRIAL.trc, or STATIC.trc TRIAL.trc (the older form of --static/--trial).",
            show_default=False,
        ),
    ] = None,
    trial: Annotated[
        Path | None, typer.Option(help="Motion trial .trc.", show_default=False)
    ] = None,
    static: Annotated[
        Path | None,
        typer.Option(
            help="Static trial .trc (2 s standing still). Without it the model is scaled on "
            "the trial's stillest window, as `markerflow process` does.",
            show_default=False,
        ),
    ] = None,
    markerset: Annotated[
        str, typer.Option(help=f"Marker set of the TRCs: {', '.join(MARKERSETS)}.")
    ] = "lstm",
) -> None:
    """Scale the OpenSim model on the static trial, then run inverse kinematics on the trial.

    Without --static, the trial's stillest window scales it, as in `markerflow process`.
    """
    import numpy as np  # numpy and OpenSim: only once the command runs

    from pipeline.errors import StaticTrialError
    from pipeline.io.trc import read_trc
    from pipeline.opensim.ik import run_ik
    from pipeline.opensim.scaling_source import scale_on_sources, scaling_sources

    static, trial = _trials(paths, static, trial)
    if markerset not in MARKERSETS:
        raise typer.BadParameter(f"use one of {', '.join(MARKERSETS)}", param_hint="--markerset")
    motion = read_trc(trial)  # a missing file fails here, by its name
    try:
        sources = scaling_sources(static, [(trial.stem, trial)], markerset)
    except StaticTrialError as exc:
        if static is not None:
            raise
        raise StaticTrialError(
            f"{trial.name}: no frames see enough of its markers to scale the model on; "
            "add --static STATIC.trc (2 s standing still)"
        ) from exc
    scaled = scale_on_sources(sources, height, mass, output, markerset)
    res = scaled.result
    ik = run_ik(res.model_path, motion, output, markerset=markerset, name=trial.stem)
    factors = np.array(list(res.scale_factors.values()))
    start, end = res.time_range_s
    on = static.name if static is not None else f"{trial.name} (no static trial)"
    console.print(
        f"scaled on {on} {start:.2f}-{end:.2f} s: factors {factors.min():.3f}-"
        f"{factors.max():.3f}, implied height {res.implied_height_m:.2f} m ({res.seconds:.1f} s)"
    )
    for why in scaled.refused:
        console.print(f"refused window {why}")
    rms_mm = 1e3 * ik.marker_rms_m
    console.print(
        f"IK on {len(ik.coordinates.times)} frames: marker RMS mean {rms_mm.mean():.1f} mm, "
        f"max {rms_mm.max():.1f} mm, worst marker {1e3 * ik.marker_max_m.max():.1f} mm "
        f"({ik.seconds:.1f} s)"
    )
    if ik.skipped_frames:
        console.print(f"skipped {len(ik.skipped_frames)} frame(s) with no markers")
    dropped = sorted(set(res.dropped) | set(ik.dropped))
    if dropped:
        console.print(f"ignored (no data): {', '.join(dropped)}")
    console.print(f"wrote {res.model_path}, {ik.mot_path}, {ik.marker_errors_path}")
