"""`markerflow bench ...`: benchmarks that print side-by-side numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from pipeline.stage_configs import DEFAULT_ENHANCER
from services.cli.bench_faults_cmd import faults as bench_faults
from services.cli.bench_real_cmd import real as bench_real
from services.cli.bench_service_cmd import service as bench_service
from services.cli.bench_speed_cmd import speed as bench_speed
from services.cli.errors import friendly
from services.cli.progress import step_progress

bench_app = typer.Typer(help="Accuracy and speed benchmarks.", no_args_is_help=True)
console = Console()


@bench_app.command("accuracy")
@friendly
def accuracy(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    quick: Annotated[bool, typer.Option(help="Short clip of each motion (< 2 min).")] = False,
    motions: Annotated[str, typer.Option(help="Comma-separated subset of motions.")] = "",
    noise_mm: Annotated[float, typer.Option(help="Keypoint noise, std per axis.")] = 18.0,
    enhancer: Annotated[str, typer.Option(help="Registry enhancer name.")] = DEFAULT_ENHANCER,
    workdir: Annotated[Path | None, typer.Option(help="Keep OpenSim outputs here.")] = None,
) -> None:
    """IK on true markers vs enhanced markers vs raw keypoints, per motion (Table II metrics)."""
    from benchmarks.accuracy import AccuracyConfig, markdown_table, run, write_json

    config = AccuracyConfig(
        quick=quick,
        noise_mm=noise_mm,
        enhancer=enhancer,
        motions=tuple(m.strip() for m in motions.split(",") if m.strip()),
    )
    names = config.motion_names()
    with step_progress() as bar:
        task = bar.add_task("accuracy", total=len(names))

        def advance(name: str) -> None:
            bar.update(task, description=f"accuracy: {name}")
            if name != names[0]:
                bar.advance(task)

        result = run(config, workdir=workdir, progress=advance)
        bar.update(task, completed=len(names), description="accuracy")
    console.print(markdown_table(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        write_json(result, json_path)
        console.print(f"wrote {json_path}")


@bench_app.command("pose")
@friendly
def pose(
    model: Annotated[str | None, typer.Option(help="Registered pose model name.")] = None,
    tiny: Annotated[bool, typer.Option(help="Use the synthetic test model.")] = False,
    frames: Annotated[int, typer.Option(help="Frames to time.")] = 64,
    batch_size: Annotated[int, typer.Option(help="Crops per inference call.")] = 8,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
) -> None:
    """ONNX pose step per frame vs bare onnxruntime session.run: pre/post overhead ratio."""
    from benchmarks.pose_overhead import main as pose_main

    argv = ["--frames", str(frames), "--batch-size", str(batch_size)]
    argv += ["--model", model] if model else []
    argv += ["--tiny"] if tiny else []
    argv += ["--json", str(json_path)] if json_path else []
    pose_main(argv)


@bench_app.command("pipeline")
@friendly
def pipeline_bench(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    quick: Annotated[bool, typer.Option(help="Static + squat, 3 s each.")] = False,
    workdir: Annotated[Path | None, typer.Option(help="Keep the session and outputs.")] = None,
) -> None:
    """Synthetic two-camera video session -> stub detector -> ... -> IK, against the truth."""
    from benchmarks.pipeline import PipelineBenchConfig, run, summary

    with console.status("rendering and processing a synthetic video session"):
        result = run(PipelineBenchConfig(quick=quick), workdir=workdir)
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        from benchmarks.accuracy import write_json

        write_json(result, json_path)
        console.print(f"wrote {json_path}")


bench_app.command("service")(bench_service)
bench_app.command("faults")(bench_faults)


@bench_app.command("consistency")
@friendly
def consistency(
    session_dir: Annotated[Path, typer.Argument(help="Directory holding session.json.")],
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    workdir: Annotated[
        Path | None, typer.Option(help="Outputs per camera subset (default: SESSION/consistency)")
    ] = None,
    sizes: Annotated[str, typer.Option(help="Subset sizes, e.g. '2' (default: all).")] = "",
) -> None:
    """`process` on every camera subset of >= 2 cameras, each against the whole rig (no truth)."""
    from benchmarks.consistency import ConsistencyConfig, run, summary, write_json

    config = ConsistencyConfig(sizes=tuple(int(s) for s in sizes.split(",") if s.strip()))
    work = workdir or Path(session_dir) / "consistency"
    with console.status("processing every camera subset") as status:
        result = run(
            Path(session_dir), work, bench=config, progress=lambda s: status.update(f"cameras {s}")
        )
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        write_json(result, json_path)
        console.print(f"wrote {json_path}")


@bench_app.command("uncertainty")
@friendly
def uncertainty(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    fit: Annotated[
        bool,
        typer.Option(
            "--fit",
            help="Refit pipeline/uncertainty/calibration.json on the fitting seeds first.",
        ),
    ] = False,
    seeds: Annotated[int, typer.Option(help="Evaluation seeds per case.", min=1, max=20)] = 1,
    fit_seeds: Annotated[
        int, typer.Option(help="Fitting seeds per case (with --fit).", min=1, max=20)
    ] = 1,
    cameras: Annotated[str, typer.Option(help="Camera counts, comma-separated.")] = "2,3,4",
    motions: Annotated[str, typer.Option(help="Motions, comma-separated.")] = "walk,squat",
    workdir: Annotated[
        Path | None, typer.Option(help="Keep the sessions here (and reuse those it holds).")
    ] = None,
) -> None:
    """Coverage of the stated per-DOF intervals on synthetic sessions with known truth."""
    from benchmarks.uncertainty import UncertaintyBenchConfig, run, summary
    from pipeline.io.atomic import write_json_atomic
    from pipeline.uncertainty.intervals import CALIBRATION_PATH

    config = UncertaintyBenchConfig(
        cameras=tuple(int(c) for c in cameras.split(",") if c.strip()),
        motions=tuple(m.strip() for m in motions.split(",") if m.strip()),
        seeds=seeds,
        fit_seeds=fit_seeds,
    )
    with console.status("bench uncertainty") as status:
        result = run(
            config,
            workdir=workdir,
            refit=CALIBRATION_PATH if fit else None,
            progress=lambda s: status.update(f"uncertainty: {s}"),
        )
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        write_json_atomic(json_path, result)
        console.print(f"wrote {json_path}")


bench_app.command("speed")(bench_speed)
bench_app.command("real")(bench_real)


@bench_app.command("dynamics")
@friendly
def dynamics(
    data: Annotated[
        Path | None,
        typer.Option(help="OpenSim's Gait10dof18musc walking example (default: ../shared)"),
    ] = None,
    foot: Annotated[str, typer.Option(help="whose gait cycle: r, or l (held out of tuning)")] = "r",
    mesh_intervals: Annotated[int, typer.Option(min=2, help="Moco mesh intervals")] = 50,
    out: Annotated[Path | None, typer.Option(help="keep the solve's files here")] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="write the scores")] = None,
) -> None:
    """Ground reaction forces and joint moments from the lab kinematics (torque tracking with
    Moco), against the force plates and OpenSim's inverse dynamics."""
    from benchmarks.dynamics import main

    argv = ["--foot", foot, "--mesh-intervals", str(mesh_intervals)]
    argv += ["--data", str(data)] if data is not None else []
    argv += ["--out", str(out)] if out is not None else []
    argv += ["--json", str(json_path)] if json_path is not None else []
    main(argv)
