"""The `markerflow` command. A thin layer: parse arguments, call pipeline/, print results.

Every command is one row of :data:`COMMANDS`, imported only when it runs
(services.cli.lazy_group), so `markerflow --help` starts without OpenSim, onnxruntime or cv2.
"""

from __future__ import annotations

import logging
from typing import Annotated

import typer

from services.cli import errors
from services.cli.lazy_group import LazyCommand, LazyGroup

_CLI = "services.cli"

#: Name, ``module:attribute`` and short help of every command, in the order --help lists them.
COMMANDS: tuple[LazyCommand, ...] = (
    LazyCommand(
        "enhance",
        f"{_CLI}.enhance_cmd:enhance_command",
        "Predict the 43 anatomical markers; the output .trc also carries the input keypoints.",
    ),
    LazyCommand(
        "kinematics",
        f"{_CLI}.kinematics_cmd:kinematics",
        "Scale the OpenSim model on the static trial, then run inverse kinematics on the trial.",
    ),
    LazyCommand(
        "demo",
        f"{_CLI}.demo_cmd:demo",
        "Synthetic two-camera videos -> pose (stub) -> sync -> DLT -> filter -> enhance -> IK.",
    ),
    LazyCommand(
        "process",
        f"{_CLI}.process_cmd:process",
        "Pose -> sync -> triangulation -> filtering -> enhancement -> scaling -> IK, per trial.",
    ),
    LazyCommand(
        "sample",
        f"{_CLI}.sample_cmd:sample",
        "Build a markerflow session from a real sample recording (Pose2Sim's demo).",
    ),
    LazyCommand(
        "serve",
        f"{_CLI}.serve_cmd:serve",
        "Migrate the database, start one Celery worker, and serve the API until Ctrl-C.",
    ),
    LazyCommand(
        "models", f"{_CLI}.models_cmd:models_app", "Fetch and list registry models.", "group"
    ),
    LazyCommand("synth", f"{__name__}:synth_app", "Synthetic ground-truth trials.", "group"),
    LazyCommand("bench", f"{__name__}:bench_app", "Accuracy and speed benchmarks.", "group"),
    LazyCommand(
        "calibrate",
        f"{_CLI}.calibrate_cmd:calibrate_app",
        "Camera calibration: intrinsics, extrinsics, or import from other tools.",
        "group",
    ),
    LazyCommand("users", f"{_CLI}.users_cmd:users_app", "Manage the API's users.", "group"),
    LazyCommand("tokens", f"{_CLI}.users_cmd:tokens_app", "Manage API tokens.", "group"),
    LazyCommand(
        "batch", f"{_CLI}.batch_cmd:batch_app", "Re-run many trials with new settings.", "group"
    ),
    LazyCommand(
        "train", f"{_CLI}.train_cmd:train_app", "Train markerflow's own marker enhancer.", "group"
    ),
    LazyCommand(
        "mocap", f"{_CLI}.mocap_cmd:mocap_app", "Marker-based motion capture (C3D).", "group"
    ),
)


class _Markerflow(LazyGroup):
    lazy = COMMANDS


app = typer.Typer(
    cls=_Markerflow,
    help="markerflow: markerless motion capture, from keypoints to OpenSim kinematics.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


@app.callback()
def main(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show full tracebacks and debug logs.")
    ] = False,
) -> None:
    errors.DEBUG = debug
    logging.basicConfig(
        level=logging.DEBUG if debug else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )


def synth_app() -> typer.Typer:
    """`synth`, with `synth session` from its own module."""
    from services.cli.synth_cmd import synth_app as group
    from services.cli.synth_session_cmd import synth_session

    if not any(c.name == "session" for c in group.registered_commands):
        group.command("session")(synth_session)
    return group


def bench_app() -> typer.Typer:
    """`bench`, with `bench enhancers` from the training commands."""
    from services.cli.bench_cmd import bench_app as group
    from services.cli.train_cmd import bench_enhancers

    if not any(c.name == "enhancers" for c in group.registered_commands):
        group.command("enhancers")(bench_enhancers)
    return group
