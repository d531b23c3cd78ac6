"""`bench service`'s read path: per API process count, the closed-loop latency of each
endpoint, the closed-loop throughput of the DB-backed ones and the open-loop latency of
dashboards polling them; their place in the result and the summary; and `--reads-only`, a run
of these alone (the API with no worker, no upload) for working on the API's speed."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from contextlib import ExitStack
from dataclasses import asdict
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from benchmarks.service_latency import measure_latency, measure_open_loop, measure_throughput
from benchmarks.service_stack import (
    API,
    Progress,
    ServiceBenchConfig,
    pinned,
    prepare_stack,
    scratch_postgres,
    start_api,
    tree_cpu_s,
)
from services.processes import LoggedProcess

#: Every endpoint but this one reads the database (and checks the token there).
NO_DB = "health"


def measure_reads(
    base: str,
    token: str,
    paths: dict[str, str],
    processes: int,
    config: ServiceBenchConfig,
    progress: Progress,
    api_pid: int | None = None,
) -> dict[str, Any]:
    """Latency, throughput and the open loop against an API of `processes` processes (its
    CPU, from process ``api_pid`` and its children, is read over the closed loop)."""
    db_paths = [p for name, p in paths.items() if name != NO_DB]
    plural = "es" if processes > 1 else ""
    with pinned(config.client_cpus):
        levels = ", ".join(map(str, config.clients))
        progress(f"latency: {levels} clients, {processes} API process{plural}")
        latency = measure_latency(base, token, paths, config)
        progress(f"throughput: {config.throughput_clients} clients, closed loop")
        cpu = (lambda: tree_cpu_s(api_pid)) if api_pid is not None else None
        throughput = measure_throughput(base, token, db_paths, config, cpu)
        throughput["api_processes"] = processes
        throughput["gets_per_s_per_process"] = throughput["gets_per_s"] / processes
        progress(f"open loop: {config.open_loop_clients} clients x {config.open_loop_hz:g} Hz")
        open_loop = measure_open_loop(base, token, db_paths, config)
    return {"latency": latency, "throughput": throughput, "open_loop": open_loop}


def reads_result(reads: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """`latency`, `throughput`, `open_loop`: of 1 API process (else the first measured);
    each also `..._by_api_processes`."""
    first = reads.get("1") or next(iter(reads.values()))
    out: dict[str, Any] = {}
    for key in ("latency", "throughput", "open_loop"):
        out[key] = first[key]
        out[f"{key}_by_api_processes"] = {n: r[key] for n, r in reads.items()}
    return out


def bench_config(config: ServiceBenchConfig, url: str, paths: dict[str, str]) -> dict[str, Any]:
    hidden = ("env", "database_url", "postgres_server", "workdir")
    return {
        **{k: v for k, v in asdict(config).items() if k not in hidden},
        "database": url.split(":", 1)[0],
        "broker": "embedded SQLite (kombu sqlalchemy transport)",
        "cpu_count": os.cpu_count(),
        # what uvicorn's `auto` picks: uvloop/httptools when installed, else asyncio/h11
        "uvicorn_loop": "uvloop" if find_spec("uvloop") else "asyncio",
        "uvicorn_http": "httptools" if find_spec("httptools") else "h11",
        "endpoints": paths,
    }


def run_reads(config: ServiceBenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    """The read measurements alone, on a seeded database, with no worker running."""
    say = progress or (lambda _msg: None)
    started = time.perf_counter()
    tmp = Path(config.workdir or tempfile.mkdtemp(prefix="markerflow-bench-reads-"))
    tmp.mkdir(parents=True, exist_ok=True)
    with ExitStack() as scratch:
        if config.workdir is None:
            scratch.callback(shutil.rmtree, tmp, ignore_errors=True)
        url = config.database_url
        if config.postgres_server:
            url = scratch.enter_context(scratch_postgres(config.postgres_server))
        stack = prepare_stack(config, tmp, url, say)
        seeded = stack.seeded
        paths = {
            NO_DB: f"{API}/health",
            "sessions": f"{API}/sessions",
            "run": f"{API}/runs/{seeded.any_run}",
            "trial_runs": f"{API}/trials/{seeded.any_trial}/runs",
        }
        reads: dict[str, Any] = {}
        for n in config.api_processes:
            say(f"starting the API ({n} process{'es' if n > 1 else ''})")
            api: LoggedProcess
            api, base = start_api(stack.env, tmp, processes=n, cpus=config.api_cpus)
            try:
                reads[str(n)] = measure_reads(base, seeded.token, paths, n, config, say, api.pid)
            finally:
                api.stop()
    return {
        "config": bench_config(config, stack.url, paths),
        **reads_result(reads),
        "seconds": time.perf_counter() - started,
    }


# --- summary ---


def _ms(x: float | None) -> str:
    return "failed" if x is None else f"{x:.1f}"


def _num(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None else f"{a / b:.2f}x"


def _errors(total: int, kinds: dict[str, int]) -> str:
    listed = ", ".join(f"{k}: {n}" for k, n in kinds.items())
    return f"{total} ({listed})" if listed else str(total)


def latency_tables(latency: dict[str, Any], processes: int) -> list[str]:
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


def reads_summary(result: dict[str, Any]) -> list[str]:
    lines: list[str] = []
    for n, latency in result["latency_by_api_processes"].items():
        lines += latency_tables(latency, int(n))
    cfg = result["config"]
    api_cpus, client_cpus = cfg["api_cpus"] or "any", cfg["client_cpus"] or "any"
    pins = f"API on CPUs {api_cpus}, load generator on {client_cpus}"
    lines += [
        f"## DB-backed GETs ({cfg['database']}; {cfg['cpu_count']} CPUs shared with the load "
        f"generator: {pins})",
        "",
        "| API processes | closed loop GETs/s | per process | API CPU ms per GET | "
        "GETs per API CPU-second | errors | "
        "open loop | p50 ms | p99 ms | max ms | errors | missed sends |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, t in result["throughput_by_api_processes"].items():
        o = result["open_loop_by_api_processes"][n]
        lines.append(
            f"| {n} | **{t['gets_per_s']:.0f}** | {t['gets_per_s_per_process']:.0f} | "
            f"{_num(t.get('api_cpu_ms_per_get'), 2)} | {_num(t.get('gets_per_api_cpu_s'), 0)} | "
            f"{_errors(t['errors'], t['error_kinds'])} | "
            f"{o['clients']} x {o['rate_hz_per_client']:g} Hz ({o['achieved_rps']:.0f}/s) | "
            f"{_ms(o['p50_ms'])} | **{_ms(o['p99_ms'])}** | {_ms(o['max_ms'])} | "
            f"{o['errors']} | {o['missed_sends']} |"
        )
    return [*lines, ""]
