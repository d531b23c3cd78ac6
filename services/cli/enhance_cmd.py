"""`markerflow enhance IN.trc --height H --mass M -o OUT.trc`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pipeline.stage_configs import DEFAULT_ENHANCER, EnhancerConfig
from services.cli.errors import friendly

console = Console()


@friendly
def enhance_command(
    input_trc: Annotated[Path, typer.Argument(help="Keypoints .trc (the 20 video keypoints).")],
    height: Annotated[float, typer.Option(help="Subject height in metres.")],
    mass: Annotated[float, typer.Option(help="Subject mass in kilograms.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output markers .trc.")],
    model: Annotated[str, typer.Option(help="Registry enhancer name.")] = DEFAULT_ENHANCER,
    max_gap_s: Annotated[float, typer.Option(help="Interpolate keypoint gaps up to this.")] = 0.2,
) -> None:
    """Predict the 43 anatomical markers; the output .trc also carries the input keypoints."""
    from pipeline.enhancement.enhancer import enhance  # onnxruntime: only once the command runs
    from pipeline.io.trc import read_trc, write_trc

    keypoints = read_trc(input_trc)
    result = enhance(keypoints, height, mass, EnhancerConfig(model=model, max_gap_s=max_gap_s))
    output.parent.mkdir(parents=True, exist_ok=True)
    write_trc(output, result.markers.merged(keypoints))
    n_bad = len(result.invalid_frames)
    console.print(
        f"{result.model} {result.version}: {keypoints.n_frames} frames, "
        f"{len(result.markers.names)} markers -> {output}"
        + (f" ({n_bad} frames invalid, left empty)" if n_bad else "")
    )
