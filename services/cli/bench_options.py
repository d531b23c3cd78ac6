"""Options several `bench` commands share, so each has one name, one help and one check."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def _pose2sim_python(value: Path | None) -> Path | None:
    if value is not None and not value.is_file():
        raise typer.BadParameter(
            f"{value} is not a file; make the venv with `python3.11 -m venv p2s && "
            "p2s/bin/pip install pose2sim==0.10.49` and give p2s/bin/python"
        )
    return value


Pose2SimPython = Annotated[
    Path | None,
    typer.Option(
        "--pose2sim-python",
        help="Python of a venv with pose2sim==0.10.49: also run Pose2Sim on the same 2D "
        "keypoints, to compare.",
        callback=_pose2sim_python,
    ),
]
