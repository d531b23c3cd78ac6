"""`markerflow train ...`: build enhancer training data, train, export, run a preset; and
`markerflow bench enhancers` (registered by the lead under the bench group)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.bench_options import Pose2SimPython
from services.cli.errors import friendly
from services.cli.progress import step_progress

train_app = typer.Typer(help="Train markerflow's own marker enhancer.", no_args_is_help=True)
console = Console()

C3dOpt = Annotated[list[Path] | None, typer.Option("--c3d", help="C3D mocap file (repeatable).")]
MotOpt = Annotated[list[Path] | None, typer.Option("--mot", help="OpenSim .mot (repeatable).")]


def _bench_enhancer(name: str, model_dir: Path, quick: bool, progress) -> dict:
    """`bench enhancers` on a freshly trained model next to opencap-v0.3."""
    from benchmarks.enhancers import EnhancersBenchConfig
    from benchmarks.enhancers import run as run_bench

    cfg = EnhancersBenchConfig(
        quick=quick, enhancers=("opencap-v0.3",), candidates=((name, str(model_dir)),)
    )
    return run_bench(cfg, progress=progress)


def _data_config(preset: str, c3d: list[Path] | None, mot: list[Path] | None, workers: int | None):
    from dataclasses import replace

    from training.presets import get_preset

    data = replace(
        get_preset(preset).data,
        c3d_files=tuple(str(p) for p in c3d or ()),
        mot_files=tuple(str(p) for p in mot or ()),
    )
    return replace(data, workers=workers) if workers else data


@train_app.command("run")
@friendly
def run(
    preset: Annotated[
        str, typer.Option(help="small (2-core CPU, < 45 min) or full (GPU).")
    ] = "small",
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")] = Path(
        "training-output"
    ),
    name: Annotated[
        str, typer.Option(help="Registry name of the new enhancer.")
    ] = "markerflow-lstm",
    version: Annotated[str, typer.Option(help="Its version.")] = "0.1",
    c3d: C3dOpt = None,
    mot: MotOpt = None,
    workers: Annotated[int | None, typer.Option(help="Data processes (preset default).")] = None,
    bench: Annotated[bool, typer.Option(help="Run bench enhancers on the result.")] = True,
    ship: Annotated[bool, typer.Option(help="Copy the model to models/<name>/<version>/.")] = False,
    reuse_data: Annotated[
        bool, typer.Option(help="Reuse out/data when its config matches.")
    ] = True,
    features: Annotated[
        str | None,
        typer.Option(
            help="The body model's input keypoints: body-15 (v0.3's) or body-13-no-small-toe "
            "(for layouts without small toes, e.g. BlazePose). Default: the preset's."
        ),
    ] = None,
) -> None:
    """Data, training (body and arm), ONNX export, evaluation and model card, end to end."""
    from training.presets import get_preset, with_features
    from training.run import run_preset

    p = get_preset(preset)
    if features is not None:
        p = with_features(p, features)
    data = _data_config(preset, c3d, mot, workers)
    ship_to = Path(__file__).resolve().parents[2] / "models" / name / version if ship else None
    with step_progress() as bar:
        tasks: dict[str, int] = {}

        def on_event(kind: str, e: dict) -> None:
            if kind == "data":
                key = f"data: {e['stage'].split()[0]}"
                if key not in tasks:
                    tasks[key] = bar.add_task(key, total=e["total"])
                bar.update(tasks[key], completed=e["done"])
            elif kind == "epoch":
                key = f"train {e['part']}"
                if key not in tasks:
                    tasks[key] = bar.add_task(key, total=None)
                bar.update(
                    tasks[key],
                    completed=e["epoch"],
                    description=f"{key}: epoch {e['epoch']} val {e['val_rmse_mm']:.1f} mm",
                )
            elif kind == "bench":
                if "bench" not in tasks:
                    tasks["bench"] = bar.add_task("bench", total=None)
                bar.update(tasks["bench"], description=f"bench: {e['motion']}", advance=1)

        report = run_preset(
            p,
            out,
            name,
            version,
            data=data,
            reuse_data=reuse_data,
            bench=_bench_enhancer if bench else None,
            ship_to=ship_to,
            on_event=on_event,
        )
    if report["bench"]:
        from benchmarks.enhancers import markdown_table

        console.print(
            markdown_table(report["bench"]), markup=False, highlight=False, soft_wrap=True
        )
    t = report["timings"]
    console.print(
        f"total {t['total_s'] / 60:.1f} min (data {t['data_s'] / 60:.1f}, train "
        f"{t['train_s'] / 60:.1f}, bench {t['bench_s'] / 60:.1f}); model in {report['model_dir']}; "
        f"registry entry in {out / 'manifest_block.toml'}"
    )


@train_app.command("data")
@friendly
def data(
    out: Annotated[Path, typer.Option("--out", "-o", help="Dataset folder.")],
    preset: Annotated[str, typer.Option(help="Preset whose data config to use.")] = "small",
    c3d: C3dOpt = None,
    mot: MotOpt = None,
    workers: Annotated[int | None, typer.Option(help="Processes (preset default).")] = None,
) -> None:
    """Synthesize training shards (NPZ) in parallel, with dataset.json."""
    from training.dataset import build

    cfg = _data_config(preset, c3d, mot, workers)
    with step_progress() as bar:
        tasks: dict[str, int] = {}

        def progress(i: int, n: int, stage: str) -> None:
            key = stage.split()[0]
            if key not in tasks:
                tasks[key] = bar.add_task(key, total=n)
            bar.update(tasks[key], completed=i)

        summary = build(cfg, out, progress=progress)
    console.print(f"{summary['hours']:.2f} h of motion; frames by split {summary['frames']}")


@train_app.command("fit")
@friendly
def fit(
    data_dir: Annotated[Path, typer.Option("--data", help="Dataset folder (train data).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Checkpoint/log folder.")],
    part: Annotated[str, typer.Option(help="body or arm.")] = "body",
    arch: Annotated[str, typer.Option(help="linear, lstm or transformer.")] = "lstm",
    preset: Annotated[
        str, typer.Option(help="Preset whose training config to start from.")
    ] = "small",
    lr: Annotated[float | None, typer.Option(help="Learning rate (preset default).")] = None,
    max_minutes: Annotated[float | None, typer.Option(help="Time budget.")] = None,
    seed: Annotated[int, typer.Option(help="Seed.")] = 0,
) -> None:
    """Train one sub-model; writes best.pt, log.json and curves.png."""
    from dataclasses import replace

    from training.presets import get_preset
    from training.train import train

    if part not in ("body", "arm") or arch not in ("linear", "lstm", "transformer"):
        raise typer.BadParameter("part must be body/arm and arch linear/lstm/transformer")
    p = get_preset(preset)
    base = p.body if part == "body" else p.arm
    schedule = "warmup" if arch == "transformer" else base.schedule
    cfg = replace(
        base,
        part=part,
        model=replace(base.model, arch=arch),
        seed=seed,
        lr=lr or base.lr,
        schedule=schedule,
        max_minutes=max_minutes or base.max_minutes,
    )
    result = train(
        cfg,
        data_dir,
        out,
        progress=lambda r: console.print(
            f"{part} epoch {r['epoch']}: train {r['train_loss']:.2e} val {r['val_loss']:.2e} "
            f"({r['val_rmse_mm']:.1f} mm)"
        ),
    )
    console.print(json.dumps({k: v for k, v in result.summary().items() if k != "config"}))


@train_app.command("export")
@friendly
def export(
    body: Annotated[Path, typer.Option(help="Body best.pt.")],
    arm: Annotated[Path, typer.Option(help="Arm best.pt.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Model folder (name/version).")],
) -> None:
    """Export two checkpoints to ONNX (checked against PyTorch to 1e-4) with mean/std."""
    from pipeline.markers import DEFAULT_FEATURES
    from training.export import write_part
    from training.train import load_checkpoint

    for part, path in (("body", body), ("arm", arm)):
        model, mean, std, cfg = load_checkpoint(path)
        err = write_part(model, part, mean, std, out, cfg.get("features", DEFAULT_FEATURES))
        console.print(f"{part}: {out / part / 'model.onnx'} (max |ONNX - torch| {err:.1e})")


@friendly
def bench_enhancers(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    quick: Annotated[bool, typer.Option(help="Short clips, 256 test windows (< 5 min).")] = False,
    candidate: Annotated[
        list[str] | None, typer.Option(help="Unregistered NAME=FOLDER to include (repeatable).")
    ] = None,
    motions: Annotated[str, typer.Option(help="Comma-separated subset of motions.")] = "",
    placements: Annotated[
        str,
        typer.Option(help="Placement conditions, comma-separated ('' for none)."),
    ] = "v03_fitted,blazepose,shifted",
    real: Annotated[
        bool,
        typer.Option(
            help="Also run every registered enhancer on the real sample (`bench real`) and add "
            "enhancers.NAME.real (skipped, with a note, when the sample is not installed)."
        ),
    ] = True,
    workdir: Annotated[
        Path, typer.Option(help="Where --real keeps the sample and its runs.")
    ] = Path("bench-output/real"),
    pose2sim_python: Pose2SimPython = None,
    c3d: C3dOpt = None,
    real_motion_s: Annotated[
        float, typer.Option(min=1.0, help="Seconds of each --c3d recording scored.")
    ] = 10.0,
) -> None:
    """Test-set RMSE and kinematic accuracy of every registered enhancer, side by side, on
    our keypoint placement, on placements no enhancer was trained on and, with --real, on the
    real sample's camera pairs (no ground truth there: agreement, not accuracy) and, with
    --c3d, on real marker-based motion driving a bench subject."""
    from benchmarks.enhancers import (
        PLACEMENTS,
        EnhancersBenchConfig,
        markdown_table,
        run,
        write_json,
    )

    pairs = []
    for c in candidate or ():
        if "=" not in c:
            raise typer.BadParameter(f"--candidate wants NAME=FOLDER, got {c!r}")
        n, folder = c.split("=", 1)
        pairs.append((n, folder))
    cfg = EnhancersBenchConfig(
        quick=quick,
        candidates=tuple(pairs),
        motions=tuple(m.strip() for m in motions.split(",") if m.strip()),
        placements=tuple(p.strip() for p in placements.split(",") if p.strip()),
    )
    unknown = [p for p in cfg.placements if p not in PLACEMENTS]
    if unknown:
        raise typer.BadParameter(f"unknown placements {unknown}; choose from {PLACEMENTS}")
    with step_progress() as bar:
        task = bar.add_task("enhancers", total=None)
        result = run(cfg, progress=lambda m: bar.update(task, description=f"enhancers: {m}"))
    if c3d:
        _add_real_motion(result, cfg, c3d, real_motion_s, workdir)
    if real:
        _add_real(result, workdir, pose2sim_python)
    console.print(markdown_table(result), markup=False, highlight=False, soft_wrap=True)
    if "real_sample" in result:
        console.print(real_summary(result["real_sample"]), markup=False, soft_wrap=True)
    if c3d:
        from benchmarks.real_motion import table

        rows = {n: e["real_motion"] for n, e in result["enhancers"].items() if "real_motion" in e}
        console.print("\n".join(table(rows, [str(p) for p in c3d])), markup=False, soft_wrap=True)
    if json_path:
        write_json(result, json_path)
        console.print(f"wrote {json_path}")


def _add_real_motion(
    result: dict, cfg: object, c3d: list[Path], seconds: float, workdir: Path
) -> None:
    """``enhancers.NAME.real_motion`` (benchmarks.real_motion) and its table."""
    from benchmarks.enhancers import load_enhancers
    from benchmarks.real_motion import RealMotionConfig
    from benchmarks.real_motion import run as run_real_motion
    from models.registry import load_registry

    config = RealMotionConfig(c3d_files=tuple(str(p) for p in c3d), window_s=seconds)
    enhancers = load_enhancers(cfg)  # type: ignore[arg-type]
    registered = {e.name for e in load_registry().of_kind("enhancer")}
    with console.status("real motion") as status:
        rows = run_real_motion(
            config, enhancers, registered, workdir / "real-motion", lambda m: status.update(m)
        )
    for name, entry in rows.items():
        result["enhancers"][name]["real_motion"] = entry
    result.setdefault("config", {})["real_motion"] = {
        "c3d_files": [Path(p).name for p in config.c3d_files],
        "window_s": config.window_s,
        "seed": config.seed,
    }


def real_summary(real: dict) -> str:
    from benchmarks.real import summary

    return summary(real)


def _add_real(result: dict, workdir: Path, pose2sim_python: Path | None) -> None:
    """``enhancers.NAME.real`` from `bench real` on the real sample, for the registered ones
    (an unregistered candidate cannot run through `process`)."""
    from benchmarks.real import run as run_real
    from models.registry import RegistryError, load_registry
    from pipeline.errors import ModelAssetError
    from pipeline.pose.cards import get_pose_model
    from services.cli.bench_real_cmd import enhancers_for
    from services.cli.sample_cmd import sample_session

    try:
        session = sample_session(workdir)
        layout = get_pose_model(None).layout
    except (ModelAssetError, RegistryError) as exc:
        result["real_skipped"] = str(exc)
        console.print(f"real sample skipped: {exc}")
        return
    registered = {e.name for e in load_registry().of_kind("enhancer")}
    names = [n for n in enhancers_for(layout, "") if n in registered]
    names = [n for n in names if n in result["enhancers"]]
    with console.status("enhancers on the real sample") as status:
        real = run_real(
            session,
            workdir / "runs",
            names,
            progress=lambda m: status.update(m),
            pose2sim_python=pose2sim_python,
        )
    result["real_sample"] = real
    for name, entry in real["enhancers"].items():
        result["enhancers"][name]["real"] = entry["real"]
