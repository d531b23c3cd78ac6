"""`markerflow bench real`: the real Pose2Sim sample from its videos, pairs vs the whole rig."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pipeline.config import default_of, help_text
from services.cli.bench_options import Pose2SimPython
from services.cli.errors import friendly

console = Console()


def enhancers_for(layout: str, wanted: str) -> list[str]:
    """The layout's default enhancer first, then every other installed one (or ``wanted``)."""
    from models.registry import load_registry
    from pipeline.enhancement.choice import default_enhancer

    default = default_enhancer(layout)
    if wanted:
        names = [n.strip() for n in wanted.split(",") if n.strip()]
        return sorted(names, key=lambda n: n != default)
    others = [
        e.name for e in load_registry().of_kind("enhancer") if e.name != default and not e.verify()
    ]
    return [default, *sorted(others)]


@friendly
def real(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    workdir: Annotated[
        Path, typer.Option(help="The sample session and every run's outputs.")
    ] = Path("bench-output/real"),
    enhancers: Annotated[
        str,
        typer.Option(help="Comma-separated enhancers (default: the layout's default, then all)."),
    ] = "",
    pose2sim_python: Pose2SimPython = None,
    pose: Annotated[str, typer.Option(help=help_text("pose.model"))] = default_of("pose.model"),
) -> None:
    """The real Pose2Sim sample (`markerflow sample pose2sim-demo`) from its videos through a
    registered pose model (`--pose`): pose per camera, reprojection, every camera pair and the
    disjoint pairs against the whole rig, per step seconds, per enhancer."""
    from benchmarks.real import run, summary, write_json
    from pipeline.config import RunConfig
    from pipeline.pose.cards import get_pose_model
    from services.cli.sample_cmd import sample_session

    choice = RunConfig.from_dict({"pose": {"model": pose}}).pose
    if choice.model == "stub":
        raise typer.BadParameter(
            "the real sample needs a pose model, not the stub", param_hint="--pose"
        )
    card = get_pose_model(None if choice.model == "auto" else choice.model)
    session = sample_session(workdir)
    names = enhancers_for(card.layout, enhancers)
    with console.status(f"bench real ({card.name})") as status:
        result = run(
            session,
            workdir / "runs",
            names,
            progress=lambda s: status.update(s),
            pose2sim_python=pose2sim_python,
            pose=choice,
        )
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        write_json(result, json_path)
        console.print(f"wrote {json_path}")
