"""`markerflow bench service`: the API and the queue under load, on this machine.

One run starts a real stack on 127.0.0.1 (a uvicorn subprocess serving the production app on a
scratch, migrated SQLite database with the embedded SQLite broker, and real `celery worker`
subprocesses) and measures, side by side:

1. GET latency p50/p99 of a few read endpoints under 50 and 200 concurrent clients
   (aiohttp, connection limit = clients, a fixed number of requests per client), against
   the API as 1 uvicorn process and then as 2 (`--workers 2`), with no worker running;
2. upload throughput and the API process's peak-RSS growth while a large keypoints `.npz`
   streams in (generated on the fly, chunk by chunk: nothing that size is held in memory);
3. queue overhead per trial: wall time from `POST /trials/{id}/process` to the run's
   `finished_at`, minus the sum of its steps' seconds (2D-keypoint uploads: no pose cost);
4. batch throughput of the same trials with a worker of `--concurrency 1` and of 2.

Client and server share the machine's cores, so latencies include the client's own work.
"""

from __future__ import annotations

import argparse
import math
import os
import secrets
import shutil
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import httpx

from benchmarks.service_latency import measure_latency
from benchmarks.service_queue import measure_batch, measure_overhead
from benchmarks.service_stack import (
    API,
    GIB,
    MB,
    Progress,
    ServiceBenchConfig,
    seed_stack,
    start_api,
    start_worker,
)
from benchmarks.service_upload import measure_upload
from services.processes import LoggedProcess

# --- the run ---


def run(config: ServiceBenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    from services.db.engine import dispose_engines
    from services.db.migrate import upgrade_head
    from services.settings import Settings
    from services.worker.embedded import worker_env

    say = progress or (lambda _msg: None)
    started = time.perf_counter()
    if config.workdir is not None:
        tmp = Path(config.workdir)
        tmp.mkdir(parents=True, exist_ok=True)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="markerflow-bench-service-"))
    procs: list[LoggedProcess] = []
    try:
        data_dir = tmp / "data"
        url = config.database_url or f"sqlite:///{data_dir / 'markerflow.db'}"
        secret = secrets.token_urlsafe(32)
        max_upload = max(2 * GIB, config.upload_bytes + 64 * MB)
        settings = Settings(
            data_dir=data_dir,
            database_url=url,
            redis_url=None,
            secret_key=secret,
            max_upload_bytes=max_upload,
        )
        settings.ensure_dirs()
        say("migrating and seeding the database")
        upgrade_head(url)
        seeded = seed_stack(url, settings, config, tmp)
        dispose_engines(url)
        base_env = {k: v for k, v in os.environ.items() if not k.startswith("MARKERFLOW_")}
        extra = {
            "MARKERFLOW_SECRET_KEY": secret,
            "MARKERFLOW_MAX_UPLOAD_BYTES": str(max_upload),
            "MARKERFLOW_DEFAULT_POSE": "stub",
            "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
            **config.env,
        }
        saved = dict(os.environ)
        try:  # worker_env starts from os.environ; give it ours without MARKERFLOW_* leftovers
            os.environ.clear()
            os.environ.update(base_env)
            env = worker_env(settings, extra)
        finally:
            os.environ.clear()
            os.environ.update(saved)

        say("starting the API and a worker (--concurrency 1)")
        api, base = start_api(env, tmp)
        procs.append(api)
        worker = start_worker(settings, env, tmp, 1)
        procs.append(worker)

        say(f"upload: streaming {config.upload_bytes / MB:.0f} MB")
        upload = measure_upload(base, seeded.token, seeded.upload_trial, api.pid, config)

        headers = {"Authorization": f"Bearer {seeded.token}"}
        with httpx.Client(base_url=base, headers=headers, timeout=60.0) as client:
            n_overhead = max(1, config.overhead_trials)
            overhead_trials = [seeded.static_trial, *seeded.dynamic_trials][:n_overhead]
            say(f"queue overhead: {len(overhead_trials)} trial(s), one at a time")
            overhead = measure_overhead(client, overhead_trials, worker, config)
            last_run = overhead["detail"][-1]["run_id"]

            paths = {
                "health": f"{API}/health",
                "sessions": f"{API}/sessions",
                "run": f"{API}/runs/{last_run}",
                "trial_runs": f"{API}/trials/{seeded.any_trial}/runs",
            }

            batch_trials = seeded.dynamic_trials[: config.batch_trials]
            say(f"batch: {len(batch_trials)} trials, worker --concurrency 1")
            batch1 = measure_batch(client, batch_trials, worker, config)
            worker.stop()
            procs.remove(worker)
            say("batch: worker --concurrency 2")
            worker = start_worker(settings, env, tmp, 2)
            procs.append(worker)
            batch2 = measure_batch(client, batch_trials, worker, config)
            # Last: at high concurrency the API may stall for a while (see error_kinds).
            worker.stop()  # idle by now; its broker polling would only add noise
            procs.remove(worker)
            latency: dict[str, Any] = {}
            for n in config.api_processes:
                if n != 1:
                    api.stop()
                    procs.remove(api)
                    api, base = start_api(env, tmp, processes=n)
                    procs.append(api)
                say(f"latency: {', '.join(map(str, config.clients))} clients, {n} API process(es)")
                latency[str(n)] = measure_latency(base, seeded.token, paths, config)

        return {
            "config": {
                **{
                    k: v
                    for k, v in asdict(config).items()
                    if k not in ("env", "database_url", "workdir")
                },
                "database": url.split(":", 1)[0],
                "broker": "embedded SQLite (kombu sqlalchemy transport)",
                "cpu_count": os.cpu_count(),
                "endpoints": paths,
            },
            "latency": latency.get("1") or next(iter(latency.values())),
            "latency_by_api_processes": latency,
            "upload": upload,
            "queue_overhead_s": overhead,
            "batch": {
                "workers_1": batch1,
                "workers_2": batch2,
                "speedup": batch2["trials_per_min"] / batch1["trials_per_min"],
            },
            "seconds": time.perf_counter() - started,
        }
    finally:
        for proc in reversed(procs):
            proc.stop()
        if config.workdir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else str(x)


def _ms(x: float | None) -> str:
    return "failed" if x is None else f"{x:.1f}"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None else f"{a / b:.2f}x"


def _latency_tables(latency: dict[str, Any], processes: int) -> list[str]:
    lines = [f"## API latency (ms), {processes} API process{'es' if processes > 1 else ''}", ""]
    levels = list(latency)
    head = "| endpoint | " + " | ".join(f"p50 @{c} | p99 @{c}" for c in levels)
    ratio = len(levels) == 2
    if ratio:
        head += f" | p50 ratio {levels[1]}/{levels[0]} | p99 ratio"
    lines += [head + " |", "|" + "---|" * (1 + 2 * len(levels) + 2 * ratio)]
    for name in latency[levels[0]]:
        cells = []
        for c in levels:
            v = latency[c][name]
            cells += [_ms(v["p50_ms"]), _ms(v["p99_ms"])]
        if ratio:
            a, b = latency[levels[0]][name], latency[levels[1]][name]
            cells += [_ratio(b["p50_ms"], a["p50_ms"]), _ratio(b["p99_ms"], a["p99_ms"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| endpoint | " + " | ".join(f"ok req/s @{c} | errors @{c}" for c in levels)]
    lines[-1] += " |"
    lines.append("|" + "---|" * (1 + 2 * len(levels)))
    for name in latency[levels[0]]:
        cells = []
        for c in levels:
            v = latency[c][name]
            kinds = ", ".join(f"{k}: {n}" for k, n in v["error_kinds"].items()) or "0"
            cells += [f"{v['rps']:.0f}", f"{v['errors']} ({kinds})" if v["errors"] else kinds]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def summary(result: dict[str, Any]) -> str:
    lines: list[str] = []
    for n, latency in result["latency_by_api_processes"].items():
        lines += _latency_tables(latency, int(n))
    u = result["upload"]
    lines += [
        "## Upload",
        "",
        f"{u['bytes'] / MB:.0f} MB in {u['seconds']:.2f} s = **{u['mb_per_s']:.0f} MB/s**; "
        f"API peak RSS {u['api_peak_rss_before_mb']:.0f} -> {u['api_peak_rss_after_mb']:.0f} MB "
        f"(growth **{u['api_peak_rss_growth_mb']:.1f} MB**, "
        f"{u['api_peak_rss_growth_mb'] / (u['bytes'] / MB) * 100:.2f}% of the file)",
        "",
        "## Queue overhead per trial (wall from POST /process to done, minus step seconds)",
        "",
        "| trial | wall s | steps s | overhead s |",
        "|---|---|---|---|",
    ]
    q = result["queue_overhead_s"]
    for d in q["detail"]:
        lines.append(
            f"| {d['trial_id']} | {d['wall_s']:.2f} | {d['steps_s']:.2f} | {d['overhead_s']:.2f} |"
        )
    lines += [
        "",
        f"mean **{q['mean']:.2f} s** ({q['overhead_fraction'] * 100:.0f}% of wall time)",
        "",
    ]
    b = result["batch"]
    w1, w2 = b["workers_1"], b["workers_2"]
    lines += [
        f"## Batch throughput ({w1['trials']} trials, {result['config']['cpu_count']} CPUs)",
        "",
        "| worker | seconds | trials/min |",
        "|---|---|---|",
        f"| --concurrency 1 | {w1['seconds']:.1f} | {w1['trials_per_min']:.2f} |",
        f"| --concurrency 2 | {w2['seconds']:.1f} | {w2['trials_per_min']:.2f} |",
        "",
        f"speedup 2 vs 1: **{_fmt(b['speedup'])}x**",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller counts, 200 MB upload")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--database-url", default=None, help="default: a scratch SQLite file")
    args = parser.parse_args(argv)
    config = ServiceBenchConfig.quick_config() if args.quick else ServiceBenchConfig()
    if args.database_url:
        config = ServiceBenchConfig(**{**asdict(config), "database_url": args.database_url})
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"... [{time.perf_counter() - t0:5.0f} s] {msg}", file=sys.stderr, flush=True)

    result = run(config, progress=progress)
    print(summary(result))
    if args.json:
        from benchmarks.accuracy import write_json

        write_json(result, args.json)
    return result


if __name__ == "__main__":
    main()
