"""`markerflow mocap ...`: marker-based motion capture files to OpenSim coordinates."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.errors import friendly

mocap_app = typer.Typer(help="Marker-based motion capture (C3D).", no_args_is_help=True)
console = Console()


@mocap_app.callback()
def mocap() -> None:
    """Marker-based motion capture (C3D) to OpenSim coordinates."""


@mocap_app.command("to-coordinates")
@friendly
def to_coordinates(
    c3d: Annotated[Path, typer.Argument(help="The .c3d file (mm or m, Z up).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="The .mot to write (degrees).")],
    markerset: Annotated[str, typer.Option(help="Marker set in models/markersets/.")] = "cmu",
    rate_hz: Annotated[float, typer.Option(help="Resample to this rate (0 keeps it).")] = 60.0,
    workdir: Annotated[
        Path | None, typer.Option(help="Keep the scaled model and OpenSim files here.")
    ] = None,
) -> None:
    """Scale the Pose2Sim model to the subject (marker placer on a still frame), then IK."""
    import tempfile

    import numpy as np

    from pipeline.opensim.mocap import MocapConfig, c3d_to_coordinates

    cfg = MocapConfig(markerset=markerset, rate_hz=rate_hz or None)
    with tempfile.TemporaryDirectory(prefix="markerflow-mocap-") as tmp:
        folder = workdir or Path(tmp)
        result = c3d_to_coordinates(c3d, folder, cfg, mot_path=out)
    n = result.coordinates.values.shape[0]
    rms = 1e3 * float(np.nanmedian(result.marker_rms_m))
    console.print(
        f"wrote {out}: {n} frames, scaled on {result.static_s[0]:.2f}-{result.static_s[1]:.2f} s, "
        f"median IK marker RMS {rms:.1f} mm ({result.seconds:.1f} s)"
    )
