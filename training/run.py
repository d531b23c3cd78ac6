"""A preset end to end: data -> train body and arm -> ONNX export -> evaluation -> model card.

Layout of ``out_dir``: ``data/`` (shards, dataset.json), ``body/`` and ``arm/`` (best.pt,
log.json, curves.png), ``model/<name>/<version>/`` (what ships: body/, arm/, card.json),
``manifest_block.toml`` (the registry entry) and ``report.json`` (timings, metrics, bench).
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import shutil
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from pathlib import Path

from training.augment import part_for
from training.card import build_card, write_card
from training.dataset import DatasetConfig, build
from training.export import manifest_block, write_part
from training.presets import Preset
from training.train import TrainConfig, TrainResult, train

log = logging.getLogger(__name__)
Event = Callable[[str, dict], None]
#: Benchmarks the finished model: (name, model folder, quick, progress per motion) -> the bench
#: report. Passed in by the caller so training does not depend on benchmarks.
BenchRunner = Callable[[str, Path, bool, Callable[[str], None]], dict]


def _train_worker(cfg: TrainConfig, data_dir: str, out_dir: str, queue: object) -> dict:
    """Process entry point: train one part, export nothing, return the summary."""
    import torch

    torch.set_num_threads(cfg.threads)

    def report(row: dict) -> None:
        queue.put(row)  # type: ignore[attr-defined]

    result = train(cfg, data_dir, out_dir, progress=report)
    return result.summary()


def _train_parts(
    preset: Preset, data_dir: Path, out: Path, on_event: Event | None
) -> dict[str, TrainResult | dict]:
    from training.train import load_checkpoint

    cfgs = {"body": preset.body, "arm": preset.arm}
    if not preset.parallel_parts:
        results: dict[str, TrainResult | dict] = {}
        for part, cfg in cfgs.items():
            results[part] = train(
                cfg, data_dir, out / part, progress=lambda r: on_event and on_event("epoch", r)
            )
        return results
    ctx = multiprocessing.get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(2, mp_context=ctx) as pool:
        queue = manager.Queue()
        jobs = {
            p: pool.submit(_train_worker, c, str(data_dir), str(out / p), queue)
            for p, c in cfgs.items()
        }
        while not all(j.done() for j in jobs.values()):
            time.sleep(1.0)
            while not queue.empty():
                row = queue.get()
                if on_event:
                    on_event("epoch", row)
        summaries = {p: j.result() for p, j in jobs.items()}
    results = {}
    for part in cfgs:
        model, mean, std, _ = load_checkpoint(out / part / "best.pt")
        results[part] = {"model": model, "mean": mean, "std": std, **summaries[part]}
    return results


def run_preset(
    preset: Preset,
    out_dir: Path | str,
    name: str,
    version: str,
    data: DatasetConfig | None = None,
    reuse_data: bool = True,
    bench: BenchRunner | None = None,
    ship_to: Path | None = None,
    on_event: Event | None = None,
) -> dict:
    """Run every stage; returns report.json's content. ``ship_to``: copy the model folder
    there (e.g. models/<name>/<version>) once it is complete."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data_cfg = data or preset.data
    data_dir = out / "data"
    timings: dict[str, float] = {}

    t = time.perf_counter()
    summary_path = data_dir / "dataset.json"
    reused = False
    if reuse_data and summary_path.is_file():
        existing = json.loads(summary_path.read_text())
        reused = existing["config"] == json.loads(json.dumps(asdict(data_cfg)))
    if reused:
        dataset = json.loads(summary_path.read_text())
    else:
        dataset = build(
            data_cfg,
            data_dir,
            progress=lambda i, n, s: (
                on_event and on_event("data", {"done": i, "total": n, "stage": s})
            ),
        )
    timings["data_s"] = time.perf_counter() - t
    if on_event:
        on_event("stage", {"stage": "data", "seconds": timings["data_s"], "reused": reused})

    t = time.perf_counter()
    results = _train_parts(preset, data_dir, out, on_event)
    timings["train_s"] = time.perf_counter() - t

    t = time.perf_counter()
    model_dir = out / "model" / name / version
    if model_dir.exists():
        shutil.rmtree(model_dir)
    parts_info = {}
    for part, r in results.items():
        if isinstance(r, TrainResult):
            model, mean, std, info = r.model, r.mean, r.std, r.summary()
        else:
            model, mean, std = r["model"], r["mean"], r["std"]
            info = {k: v for k, v in r.items() if k not in ("model", "mean", "std")}
        err = write_part(model, part, mean, std, model_dir, preset.body.features)
        cfg = info["config"]
        p = part_for(part, preset.body.features)
        parts_info[part] = {
            "architecture": cfg["model"]["arch"],
            "features": list(p.features),
            "input_width": p.n_inputs,
            "output_width": p.n_outputs,
            "model": cfg["model"],
            "n_parameters": info["n_parameters"],
            "best_epoch": info["best_epoch"],
            "epochs": info["epochs"],
            "stopped": info["stopped"],
            "val_rmse_mm": info["best_val_rmse_mm"],
            "train_seconds": info["seconds"],
            "onnx_max_abs_diff": err,
            "training": {
                k: cfg[k]
                for k in (
                    "lr",
                    "schedule",
                    "batch_size",
                    "patience",
                    "steps_per_epoch",
                    "foot_weight",
                    "seed",
                )
            },
        }
    timings["export_s"] = time.perf_counter() - t

    metrics: dict = {}
    bench_result = None
    t = time.perf_counter()
    if bench is not None:
        bench_result = bench(
            name,
            model_dir,
            preset.bench_quick,
            lambda m: on_event and on_event("bench", {"motion": m}),
        )
        ours = bench_result["enhancers"][name]
        metrics = {
            "test_rmse_mm": ours["test_rmse_mm"],
            "kinematics": ours.get("kinematics"),
            "reference": {"opencap-v0.3": bench_result["enhancers"]["opencap-v0.3"]},
            "bench_config": bench_result["config"],
        }
        metrics["reference"]["opencap-v0.3"].pop("motions", None)
    timings["bench_s"] = time.perf_counter() - t

    card = build_card(
        name, version, preset.name, dataset, parts_info, metrics, preset.body.features
    )
    write_card(model_dir / "card.json", card)
    attribution = (
        "markerflow (our own weights); training used the CMU Graphics Lab Motion Capture "
        "Database (mocap.cs.cmu.edu, created with funding from NSF EIA-0196217)"
        if card["credits"]
        else ""
    )
    block = manifest_block(
        name,
        version,
        model_dir,
        f"markerflow's own LSTM marker enhancer ({preset.name} preset, {preset.body.features}): "
        f"body {parts_info['body']['input_width']}->{parts_info['body']['output_width']}, "
        f"arm {parts_info['arm']['input_width']}->{parts_info['arm']['output_width']}",
        attribution,
        preset.body.features,
    )
    (out / "manifest_block.toml").write_text(block)
    if ship_to is not None:
        if ship_to.exists():
            shutil.rmtree(ship_to)
        shutil.copytree(model_dir, ship_to)
    timings["total_s"] = time.perf_counter() - t_start
    report = {
        "preset": preset.name,
        "name": name,
        "version": version,
        "timings": timings,
        "parts": parts_info,
        "metrics": metrics,
        "bench": bench_result,
        "model_dir": str(model_dir),
        "data": card["data"]["hours_by_source"],
    }
    (out / "report.json").write_text(json.dumps(report, indent=1, default=str))
    return report


def with_external(data: DatasetConfig, c3d: list[str], mot: list[str]) -> DatasetConfig:
    return replace(data, c3d_files=tuple(c3d), mot_files=tuple(mot))
