"""`markerflow synth trial|list`: synthetic ground-truth trials from the motion library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from services.cli.errors import friendly

synth_app = typer.Typer(help="Synthetic ground-truth trials.", no_args_is_help=True)
console = Console()


@synth_app.command("trial")
@friendly
def trial(
    out_dir: Annotated[Path, typer.Argument(help="Directory for the trial's files.")],
    motion: Annotated[str, typer.Option(help="Library motion; see `markerflow synth list`.")],
    seed: Annotated[int, typer.Option(min=0, help="Fixes the subject and the motion.")],
    noise_mm: Annotated[
        float, typer.Option(min=0.0, help="Keypoint noise, std per axis per frame.")
    ] = 18.0,
    duration_s: Annotated[
        float | None, typer.Option(min=0.0, help="Clip length; default: the motion's.")
    ] = None,
    rate_hz: Annotated[float, typer.Option(min=1.0, help="Frame rate.")] = 60.0,
) -> None:
    """Write keypoints.trc, markers.trc, truth.mot and subject.json for one motion."""
    from pipeline.synthetic.trials import synthesize_trial, write_trial

    result = synthesize_trial(
        motion, seed, noise_mm=noise_mm, rate_hz=rate_hz, duration_s=duration_s
    )
    paths = write_trial(result, out_dir)
    s = result.subject
    console.print(
        f"{motion} seed {seed}: {result.markers.n_frames} frames at {rate_hz:g} Hz, "
        f"subject {s.height_m:.3f} m {s.mass_kg:.1f} kg (scale {s.scale:.3f}), "
        f"noise {noise_mm:g} mm -> {out_dir}",
        highlight=False,
    )
    for path in paths.values():
        console.print(f"  {path}", highlight=False)


@synth_app.command("list")
@friendly
def list_motions() -> None:
    """The motion library, in and out of the enhancer's training distribution."""
    from pipeline.synthetic.motions import MOTIONS

    table = Table("motion", "distribution", "default s", "description")
    for spec in MOTIONS.values():
        dist = "in" if spec.in_distribution else "out"
        table.add_row(spec.name, dist, f"{spec.default_duration_s:g}", spec.description)
    console.print(table)
