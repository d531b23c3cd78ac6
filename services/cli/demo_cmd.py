"""`markerflow demo`: synthesize a trial, enhance it, scale, run IK, and compare with the truth."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from pipeline.stage_configs import DEFAULT_ENHANCER, EnhancerConfig
from services.cli.errors import friendly
from services.cli.progress import step_progress

console = Console()
STEPS = ("synthesize", "enhance", "scale", "inverse kinematics")


@friendly
def demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write.")] = Path(
        "demo-output"
    ),
    from_keypoints: Annotated[
        bool, typer.Option(help="Skip video: start from synthetic 3D keypoints.")
    ] = False,
    seed: Annotated[int, typer.Option(help="Subject and motion seed.")] = 7,
    service: Annotated[
        bool,
        typer.Option(
            help="Through the embedded service (REST upload, queued worker): the real Pose2Sim "
            "sample with the real pose model, then a synthetic session against its truth."
        ),
    ] = False,
    keep: Annotated[bool, typer.Option(help="With --service: keep the server up.")] = False,
    port: Annotated[int, typer.Option(help="With --service: the API's port.")] = 8000,
) -> None:
    """Synthetic two-camera videos -> pose (stub) -> sync -> DLT -> filter -> enhance -> IK."""
    if service:
        from services.cli.service_demo import service_demo

        service_demo(keep=keep, port=port)
        return
    if from_keypoints:
        keypoints_demo(output=output, seed=seed)
        return
    from benchmarks.pipeline import PipelineBenchConfig, run, summary

    config = PipelineBenchConfig(motions=("static", "walk", "squat"), duration_s=3.0, seed=seed)
    with console.status("rendering a two-camera session and processing it from video"):
        result = run(config, workdir=output)
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    root = output / "session"
    console.print(
        f"\nSession (videos, calibration.json, session.json): {root}\n"
        f"Results per trial (keypoints.trc, markers.trc, markers.c3d, kinematics.mot, "
        f"report.json): "
        f"{root}/output/\nScaled model: {root}/output/model/scaled_lstm.osim\n"
        f"Re-run it yourself: markerflow process {root} --pose stub"
    )


def keypoints_demo(
    output: Annotated[Path, typer.Option("-o", "--output", help="Where to write.")] = Path(
        "demo-output"
    ),
    motion: Annotated[str, typer.Option(help="Library motion for the dynamic trial.")] = "walk",
    seed: Annotated[int, typer.Option(help="Subject and motion seed.")] = 7,
    noise_mm: Annotated[float, typer.Option(help="Keypoint noise, std per axis.")] = 18.0,
    enhancer: Annotated[str, typer.Option(help="Registry enhancer.")] = DEFAULT_ENHANCER,
) -> None:
    """Synthetic subject -> 3D keypoints (with noise) -> enhanced markers -> scaled model -> IK."""
    # OpenSim, onnxruntime and scipy: only once the command runs
    from pipeline.enhancement.enhancer import enhance
    from pipeline.io.trc import write_trc
    from pipeline.metrics import kinematic_error
    from pipeline.opensim.ik import run_ik
    from pipeline.opensim.scaling import scale_model
    from pipeline.synthetic.trials import synthesize_trial, write_trial

    seconds: dict[str, float] = {}
    with step_progress() as bar:
        task = bar.add_task(STEPS[0], total=len(STEPS))

        def step(name: str) -> None:
            bar.update(task, description=name)

        t0 = time.perf_counter()
        static = synthesize_trial("static", seed, noise_mm=noise_mm)
        trial = synthesize_trial(motion, seed, noise_mm=noise_mm)
        write_trial(static, output / "truth" / "static")
        write_trial(trial, output / "truth" / motion)
        seconds["synthesize"] = time.perf_counter() - t0
        bar.advance(task)

        step(STEPS[1])
        t0 = time.perf_counter()
        subject = trial.subject
        cfg = EnhancerConfig(model=enhancer)
        enhanced = {}
        for name, t in (("static", static), (motion, trial)):
            res = enhance(t.keypoints, subject.height_m, subject.mass_kg, cfg)
            enhanced[name] = res.markers.merged(t.keypoints)
            write_trc(output / name / "markers.trc", enhanced[name])
        seconds["enhance"] = time.perf_counter() - t0
        bar.advance(task)

        step(STEPS[2])
        scaled = scale_model(
            enhanced["static"], subject.height_m, subject.mass_kg, output / "opensim"
        )
        seconds["scale"] = scaled.seconds
        bar.advance(task)

        step(STEPS[3])
        ik = run_ik(scaled.model_path, enhanced[motion], output / motion, name="kinematics")
        seconds["inverse kinematics"] = ik.seconds
        bar.advance(task)

    err = kinematic_error(trial.coordinates, ik.coordinates)
    factors = [f for xyz in scaled.scale_factors.values() for f in xyz]
    console.print(
        f"\n[bold]Subject[/] seed {seed}: height {subject.height_m:.2f} m, mass "
        f"{subject.mass_kg:.1f} kg (model scale {subject.scale:.3f}); "
        f"motion [bold]{motion}[/], {trial.keypoints.n_frames} frames at "
        f"{trial.rate_hz:g} Hz, keypoint noise {noise_mm:g} mm"
    )
    console.print(
        f"[bold]Enhancer[/] {enhancer}; [bold]scaling[/] factors {min(factors):.3f}–"
        f"{max(factors):.3f} (implied height {scaled.implied_height_m:.2f} m); "
        f"[bold]IK[/] marker RMS {1000 * ik.marker_rms_m.mean():.1f} mm mean, "
        f"{1000 * ik.marker_max_m.max():.1f} mm worst"
    )
    table = Table("joint angle error vs truth", "RMSE", title=None)
    worst = sorted(err.rot_rmse_deg.items(), key=lambda kv: -kv[1])[:5]
    table.add_row("rotations, mean of 18 DOFs", f"{err.rot_mean_deg:.2f}°")
    table.add_row("rotations, worst DOF", f"{err.rot_max_deg:.2f}° ({worst[0][0]})")
    table.add_row("pelvis translations, mean", f"{err.trans_mean_mm:.1f} mm")
    for name, value in worst[1:]:
        table.add_row(f"  {name}", f"{value:.2f}°")
    console.print(table)
    console.print(
        "Paper Table II for reference (real video): LSTM-enhanced 4.1° mean / 8.7° max; "
        "raw keypoints 9.6° / 43.1°."
    )
    console.print("Seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in seconds.items()))
    console.print(
        f"Outputs: {output}/{motion}/markers.trc, {ik.mot_path}, {ik.marker_errors_path}, "
        f"{scaled.model_path}; ground truth in {output}/truth/"
    )
