"""`markerflow kinematics STATIC.trc TRIAL.trc --height H --mass M -o DIR`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from pipeline.io.trc import read_trc
from pipeline.opensim.ik import run_ik
from pipeline.opensim.scaling import scale_model
from pipeline.opensim.setup import MARKERSETS
from services.cli.errors import friendly

console = Console(highlight=False, soft_wrap=True)


@friendly
def kinematics(
    static: Annotated[Path, typer.Argument(help="Static trial .trc (stand still for 2 s).")],
    trial: Annotated[Path, typer.Argument(help="Motion trial .trc.")],
    height: Annotated[float, typer.Option(help="Subject height in metres.")],
    mass: Annotated[float, typer.Option(help="Subject mass in kilograms.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")],
    markerset: Annotated[
        str, typer.Option(help=f"Marker set of both TRCs: {', '.join(MARKERSETS)}.")
    ] = "lstm",
) -> None:
    """Scale the OpenSim model on the static trial, then run inverse kinematics on the trial."""
    static_traj, trial_traj = read_trc(static), read_trc(trial)
    scaled = scale_model(static_traj, height, mass, output, markerset=markerset)
    ik = run_ik(scaled.model_path, trial_traj, output, markerset=markerset, name=trial.stem)
    factors = np.array(list(scaled.scale_factors.values()))
    window = scaled.time_range_s
    console.print(
        f"scaled on {window[0]:.2f}-{window[1]:.2f} s: factors {factors.min():.3f}-"
        f"{factors.max():.3f}, implied height {scaled.implied_height_m:.2f} m "
        f"({scaled.seconds:.1f} s)"
    )
    rms_mm = 1e3 * ik.marker_rms_m
    console.print(
        f"IK on {len(ik.coordinates.times)} frames: marker RMS mean {rms_mm.mean():.1f} mm, "
        f"max {rms_mm.max():.1f} mm, worst marker {1e3 * ik.marker_max_m.max():.1f} mm "
        f"({ik.seconds:.1f} s)"
    )
    if ik.skipped_frames:
        console.print(f"skipped {len(ik.skipped_frames)} frame(s) with no markers")
    dropped = sorted(set(scaled.dropped) | set(ik.dropped))
    if dropped:
        console.print(f"ignored (no data): {', '.join(dropped)}")
    console.print(f"wrote {scaled.model_path}, {ik.mot_path}, {ik.marker_errors_path}")
