"""`markerflow synth session`: a complete synthetic session (videos, calibration, truth)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.errors import friendly
from services.cli.progress import step_progress

console = Console()


def parse_resolution(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> ``(1280, 720)``; typer.BadParameter otherwise."""
    parts = text.lower().replace(" ", "").split("x")
    if len(parts) != 2 or not all(p.isdigit() for p in parts):
        raise typer.BadParameter(f"{text!r} is not WIDTHxHEIGHT, e.g. 1280x720")
    w, h = int(parts[0]), int(parts[1])
    if w < 16 or h < 16 or w % 2 or h % 2:
        raise typer.BadParameter(f"{text!r}: width and height must be even and at least 16")
    return w, h


@friendly
def synth_session(
    out_dir: Annotated[Path, typer.Argument(help="Directory for the session.")],
    seed: Annotated[int, typer.Option(min=0, help="Fixes the subject, motions and cameras.")],
    motions: Annotated[
        str, typer.Option(help="Comma-separated library motions; see `markerflow synth list`.")
    ] = "static,walk,squat",
    resolution: Annotated[
        str, typer.Option(help="Video size WIDTHxHEIGHT, e.g. 1280x720 or 1920x1080.")
    ] = "1280x720",
    noise_mm: Annotated[
        float, typer.Option(min=0.0, help="Keypoint noise drawn into the videos, std per axis.")
    ] = 0.0,
    duration_s: Annotated[
        float | None, typer.Option(min=0.0, help="Length of every trial; default: each motion's.")
    ] = None,
) -> None:
    """Write session.json, calibration.json, videos/<trial>/<camera>.mp4 and truth/<trial>/."""
    from pipeline.synthetic.sessions import SessionConfig, write_session

    size = parse_resolution(resolution)
    names = tuple(m.strip() for m in motions.split(",") if m.strip())
    config = SessionConfig(
        motions=names, seed=seed, resolution=size, noise_mm=noise_mm, duration_s=duration_s
    )
    with step_progress() as progress:
        task = progress.add_task("rendering", total=len(names) * config.n_cameras)

        def advance(trial: str, camera: str) -> None:
            progress.update(task, advance=1, description=f"{trial}/{camera}")

        session = write_session(out_dir, config, on_video=advance)
    subject = session.document["subject"]
    console.print(
        f"seed {seed}: subject {subject['height_m']:.3f} m {subject['mass_kg']:.1f} kg, "
        f"{len(names)} trial(s) at {size[0]}x{size[1]} -> {out_dir}",
        highlight=False,
    )
    for trial, offsets in session.offsets_frames.items():
        shown = ", ".join(
            f"{name} {off:+d}" for name, off in zip(session.rig.names, offsets, strict=True)
        )
        console.print(f"  {trial}: offsets (frames) {shown}", highlight=False)
