"""`markerflow bench service`: the API and the queue under load, on this machine.

One run starts a real stack on 127.0.0.1 (a uvicorn subprocess serving the production app on a
scratch, migrated SQLite database, or with `--postgres` a scratch PostgreSQL database, with the
embedded SQLite broker, and real `celery worker` subprocesses) and measures, side by side:

1. the read path (benchmarks.service_reads), against the API as 1 uvicorn process and then
   as 2 (`--workers 2`), with no worker running: GET latency p50/p99 of a few read endpoints
   under 50 and 200 concurrent clients (aiohttp, connection limit = clients, a fixed number of
   requests per client); the closed-loop throughput of the DB-backed ones (`gets_per_s`);
   and 200 dashboards polling them once a second, an open loop (benchmarks.open_loop);
2. upload throughput and the API process's peak-RSS growth while a large keypoints `.npz`
   streams in (generated on the fly, chunk by chunk: nothing that size is held in memory);
3. queue overhead per trial: wall time from `POST /trials/{id}/process` to the run's
   `finished_at`, minus the sum of its steps' seconds (2D-keypoint uploads: no pose cost);
4. batch throughput of the same trials with a worker of `--concurrency 1` and of 2.

Client and server share the machine's cores, so latencies include the client's own work
(`--api-cpus 1 --client-cpus 0` pins them apart). `--reads-only` measures step 1 alone.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path
from typing import Any

import httpx

from benchmarks.service_queue import measure_batch, measure_overhead
from benchmarks.service_reads import (
    bench_config,
    measure_reads,
    reads_result,
    reads_summary,
    run_reads,
)
from benchmarks.service_stack import (
    API,
    MB,
    Progress,
    ServiceBenchConfig,
    prepare_stack,
    scratch_postgres,
    start_api,
    start_worker,
)
from benchmarks.service_upload import measure_upload
from services.processes import LoggedProcess

# --- the run ---


def run(config: ServiceBenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    say = progress or (lambda _msg: None)
    started = time.perf_counter()
    if config.workdir is not None:
        tmp = Path(config.workdir)
        tmp.mkdir(parents=True, exist_ok=True)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="markerflow-bench-service-"))
    procs: list[LoggedProcess] = []
    scratch = ExitStack()
    try:
        url = config.database_url
        if config.postgres_server:
            url = scratch.enter_context(scratch_postgres(config.postgres_server))
        stack = prepare_stack(config, tmp, url, say)
        url, settings, env, seeded = stack.url, stack.settings, stack.env, stack.seeded

        say("starting the API and a worker (--concurrency 1)")
        api, base = start_api(env, tmp, cpus=config.api_cpus)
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
            reads: dict[str, Any] = {}
            for n in config.api_processes:
                if n != 1:
                    api.stop()
                    procs.remove(api)
                    api, base = start_api(env, tmp, processes=n, cpus=config.api_cpus)
                    procs.append(api)
                reads[str(n)] = measure_reads(base, seeded.token, paths, n, config, say, api.pid)

        return {
            "config": bench_config(config, url, paths),
            **reads_result(reads),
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
        scratch.close()
        if config.workdir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else str(x)


def summary(result: dict[str, Any]) -> str:
    lines = reads_summary(result)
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
    parser.add_argument(
        "--postgres",
        default=None,
        metavar="SERVER_URL",
        help="a scratch database on this PostgreSQL server, e.g. "
        "postgresql+psycopg://postgres@127.0.0.1:5432/postgres (created, then dropped)",
    )
    parser.add_argument("--api-cpus", default=None, help="taskset CPU list for the API")
    parser.add_argument("--client-cpus", default=None, help="CPU list for the load generator")
    parser.add_argument(
        "--reads-only", action="store_true", help="only the read path: no worker, no upload"
    )
    parser.add_argument(
        "--api-processes", default=None, help="comma-separated, e.g. 1 (default: 1,2)"
    )
    args = parser.parse_args(argv)
    config = ServiceBenchConfig.quick_config() if args.quick else ServiceBenchConfig()
    config = replace(
        config,
        database_url=args.database_url,
        postgres_server=args.postgres,
        api_cpus=args.api_cpus,
        client_cpus=args.client_cpus,
    )
    if args.api_processes:
        processes = tuple(int(n) for n in args.api_processes.split(","))
        config = replace(config, api_processes=processes)
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"... [{time.perf_counter() - t0:5.0f} s] {msg}", file=sys.stderr, flush=True)

    if args.reads_only:
        result = run_reads(config, progress=progress)
        print("\n".join(reads_summary(result)))
    else:
        result = run(config, progress=progress)
        print(summary(result))
    if args.json:
        from benchmarks.accuracy import write_json

        write_json(result, args.json)
    return result


if __name__ == "__main__":
    main()
