"""`markerflow bench speed`: seconds per step after pose, IK on 1 vs N cores, vs Pose2Sim."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.bench_options import Pose2SimPython
from services.cli.errors import friendly

console = Console()


def _sample_keypoints(into: Path) -> tuple[Path, Path] | None:
    """The real sample's 2D keypoints (the registered pose model, once) and its calibration,
    or None when the sample is not installed (`markerflow models fetch` installs it)."""
    from pipeline.config import RunConfig
    from pipeline.errors import ModelAssetError
    from pipeline.run.pose_step import step_pose
    from pipeline.session import load_session
    from services.cli.sample_cmd import sample_session

    try:
        root = sample_session(into)
    except ModelAssetError:
        return None
    session = load_session(root)
    trial = session.trials[0]
    out = into / "sample-pose"
    for camera in session.camera_names:
        if not (out / trial.name / "pose" / f"{camera}.npz").is_file():
            console.print(f"pose model on the sample's {camera}")
            step_pose(session, trial, camera, out, RunConfig())
    return out / trial.name / "pose", root / "calibration.json"


@friendly
def speed(
    session_dir: Annotated[
        Path | None,
        typer.Argument(help="A session of 2D keypoints (default: the real sample's, see below)."),
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    demo_keypoints: Annotated[
        Path | None,
        typer.Option(
            help="Pose2Sim demo camNN.npz keypoints (default: the pose model's on the sample)."
        ),
    ] = None,
    calibration: Annotated[
        Path | None, typer.Option(help="Their calibration JSON (default: the sample's).")
    ] = None,
    pose2sim_python: Pose2SimPython = None,
    repeats: Annotated[int, typer.Option(min=1, help="Interleaved repeats (medians).")] = 2,
    ik_workers: Annotated[int, typer.Option(min=1, help="IK processes of the N-core run.")] = 2,
    ik_pairs: Annotated[
        int, typer.Option(min=1, help="IK on 1 and N cores side by side, per repeat.")
    ] = 3,
    workdir: Annotated[Path | None, typer.Option(help="Keep the session and outputs.")] = None,
    multi_person: Annotated[
        bool,
        typer.Option(
            help="Add a bystander, 1.5 m to the side, to three cameras' keypoints in the middle "
            "60% of the frames (the sample's keypoints only)."
        ),
    ] = False,
) -> None:
    """Per step on the dynamic trial, post_pose_over_ik, ik_speedup_2_vs_1_cores, the CLI's
    start-up per command (`--help`, `process --help`, `process` until its work starts) and,
    with --pose2sim-python, Pose2Sim 0.10.49 on the same keypoints. Without a session or
    keypoints: the real Pose2Sim sample (`markerflow sample pose2sim-demo`) through the
    registered pose model, else a synthetic session."""
    from benchmarks.speed import SpeedBenchConfig, run, summary

    if session_dir is None and demo_keypoints is None:
        sample = _sample_keypoints(workdir or Path("bench-output/speed-sample"))
        if sample is not None:
            demo_keypoints, calibration = sample
    config = SpeedBenchConfig(
        session_dir=session_dir,
        demo_keypoints=demo_keypoints,
        calibration=calibration,
        repeats=repeats,
        ik_workers=ik_workers,
        ik_pairs=ik_pairs,
        pose2sim_python=pose2sim_python,
        workdir=workdir,
        multi_person=multi_person,
    )
    with console.status("bench speed") as status:
        result = run(config, progress=lambda msg: status.update(msg))
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        from benchmarks.accuracy import write_json

        write_json(result, json_path)
        console.print(f"wrote {json_path}")
