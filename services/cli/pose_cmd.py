"""`markerflow models add-pose PATH ...` and `markerflow models add-detector PATH ...`."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pipeline.errors import PoseModelError
from pipeline.pose.cards import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    PoseOutput,
    add_detector_model,
    add_pose_model,
)
from pipeline.pose.layouts import LAYOUTS
from services.cli.errors import friendly

console = Console()
_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_size(text: str | None) -> tuple[int, int] | None:
    """``"288x384"`` (width x height) -> ``(288, 384)``."""
    if text is None:
        return None
    found = _SIZE.match(text)
    if not found:
        raise PoseModelError(f"--input-size {text!r} must be WIDTHxHEIGHT, e.g. 288x384")
    return int(found.group(1)), int(found.group(2))


def parse_triple(text: str, option: str) -> tuple[float, float, float]:
    """``"123.675,116.28,103.53"`` -> three floats."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise PoseModelError(f"{option} {text!r} must be three comma-separated numbers")
    return values[0], values[1], values[2]


def parse_output(text: str | None) -> PoseOutput | None:
    """``heatmap`` or ``simcc`` (or None: detect it from the model)."""
    if text is None:
        return None
    if text == "heatmap":
        return "heatmap"
    if text == "simcc":
        return "simcc"
    raise PoseModelError(f"--output {text!r} must be heatmap (HRNet) or simcc (RTMPose)")


def _csv(values: tuple[float, ...]) -> str:
    return ",".join(f"{v:g}" for v in values)


@friendly
def add_pose(
    onnx_path: Annotated[Path, typer.Argument(help="Top-down pose model (.onnx).")],
    layout: Annotated[str, typer.Option(help=f"Keypoint layout: {', '.join(LAYOUTS)}.")],
    name: Annotated[str, typer.Option(help="Name to register it under.")],
    version: Annotated[str, typer.Option(help="Version folder.")] = "1",
    input_size: Annotated[
        str | None, typer.Option(help="WIDTHxHEIGHT, e.g. 288x384; default: the model's.")
    ] = None,
    output: Annotated[
        str | None, typer.Option(help="heatmap (HRNet) or simcc (RTMPose); default: detected.")
    ] = None,
    simcc_split_ratio: Annotated[
        float | None, typer.Option(help="SimCC bins per pixel; default: from the model.")
    ] = None,
    mean: Annotated[str, typer.Option(help="RGB mean.")] = _csv(IMAGENET_MEAN),
    std: Annotated[str, typer.Option(help="RGB std.")] = _csv(IMAGENET_STD),
    license: Annotated[str, typer.Option(help="The weights' licence.")] = "unknown",
    source: Annotated[str, typer.Option(help="Where the weights came from.")] = "",
    force: Annotated[bool, typer.Option(help="Replace an existing registration.")] = False,
) -> None:
    """Register a top-down 2D pose model (copied in, sha256 recorded, signature checked)."""
    card = add_pose_model(
        onnx_path,
        layout=layout,
        name=name,
        version=version,
        input_size=parse_size(input_size),
        mean=parse_triple(mean, "--mean"),
        std=parse_triple(std, "--std"),
        output=parse_output(output),
        simcc_split_ratio=simcc_split_ratio,
        license=license,
        source=source,
        force=force,
    )
    w, h = card.input_size
    console.print(
        f"registered pose model {card.name} {card.version}: {card.layout}, {w}x{h}, "
        f"{card.output} -> {card.directory()}"
    )


@friendly
def add_detector(
    onnx_path: Annotated[Path, typer.Argument(help="Person detector (.onnx), boxes + scores.")],
    name: Annotated[str, typer.Option(help="Name to register it under.")],
    version: Annotated[str, typer.Option(help="Version folder.")] = "1",
    input_size: Annotated[
        str | None, typer.Option(help="WIDTHxHEIGHT, e.g. 640x640; default: the model's.")
    ] = None,
    score_threshold: Annotated[float, typer.Option(help="Drop boxes scoring below this.")] = 0.5,
    nms_iou: Annotated[float, typer.Option(help="Suppress boxes overlapping more.")] = 0.45,
    mean: Annotated[str, typer.Option(help="Mean, in the input's channel order.")] = "0,0,0",
    std: Annotated[str, typer.Option(help="Std, in the input's channel order.")] = "1,1,1",
    rgb: Annotated[bool, typer.Option(help="The model takes RGB (default: BGR).")] = False,
    license: Annotated[str, typer.Option(help="The weights' licence.")] = "unknown",
    source: Annotated[str, typer.Option(help="Where the weights came from.")] = "",
    force: Annotated[bool, typer.Option(help="Replace an existing registration.")] = False,
) -> None:
    """Register a person detector for top-down pose (copied in, sha256 recorded)."""
    card = add_detector_model(
        onnx_path,
        name=name,
        version=version,
        input_size=parse_size(input_size),
        score_threshold=score_threshold,
        mean=parse_triple(mean, "--mean"),
        std=parse_triple(std, "--std"),
        rgb=rgb,
        nms_iou=nms_iou,
        license=license,
        source=source,
        force=force,
    )
    w, h = card.input_size
    console.print(
        f"registered person detector {card.name} {card.version}: {w}x{h}, {card.output}, "
        f"score >= {card.score_threshold:g} -> {card.directory()}"
    )
