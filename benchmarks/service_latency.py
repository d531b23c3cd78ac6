"""`bench service` 1: the read endpoints under load. Closed loop (each client sends its next
GET when the last is answered): p50/p99 per endpoint at each level of clients, and the
throughput of the DB-backed endpoints; open loop (benchmarks.open_loop): dashboards polling
on a timer."""

from __future__ import annotations

import asyncio
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

import aiohttp
import numpy as np

from benchmarks.open_loop import api_client, open_loop
from benchmarks.service_stack import ServiceBenchConfig

# --- 1. latency ---


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


async def _hammer(
    client: aiohttp.ClientSession, path: str, clients: int, per_client: int, budget_s: float
) -> dict[str, Any]:
    """`clients` coroutines, each sending `per_client` GETs of `path` one after another
    (none started after `budget_s`). Latencies are of the 200 responses only."""

    async def get() -> tuple[int, str]:
        async with client.get(path) as r:
            return r.status, await r.text()

    # Warm-up: open the connections and touch the code path.
    await asyncio.gather(*(get() for _ in range(clients)), return_exceptions=True)
    latencies: list[float] = []
    errors: Counter[str] = Counter()
    first_error: list[str] = []
    deadline = time.perf_counter() + budget_s

    async def one_client() -> None:
        for _ in range(per_client):
            if time.perf_counter() > deadline:
                errors["not_sent_budget"] += 1
                continue
            t0 = time.perf_counter()
            try:
                status, text = await get()
            except (aiohttp.ClientError, TimeoutError) as exc:
                errors[type(exc).__name__] += 1
                continue
            if status != 200:
                errors[str(status)] += 1
                first_error[:] = first_error or [text[:300]]
                continue
            latencies.append(time.perf_counter() - t0)

    t0 = time.perf_counter()
    await asyncio.gather(*(one_client() for _ in range(clients)))
    elapsed = time.perf_counter() - t0
    return {  # None: no request succeeded (see error_kinds)
        "p50_ms": _pct(latencies, 50) * 1e3 if latencies else None,
        "p99_ms": _pct(latencies, 99) * 1e3 if latencies else None,
        "requests": len(latencies),
        "errors": sum(v for k, v in errors.items() if k != "not_sent_budget"),
        "error_kinds": dict(errors),
        "first_error": first_error[0] if first_error else None,
        "rps": len(latencies) / elapsed,
    }


async def _drain(client: aiohttp.ClientSession, probe: str, timeout_s: float) -> bool:
    """Wait until an authenticated GET is answered promptly again, so requests left queued in
    the API by the previous measurement do not count against the next one."""
    deadline = time.perf_counter() + timeout_s
    while time.perf_counter() < deadline:
        try:
            async with client.get(probe, timeout=aiohttp.ClientTimeout(total=5.0)) as r:
                if r.status == 200:
                    return True
        except (aiohttp.ClientError, TimeoutError):
            pass
        await asyncio.sleep(1.0)
    return False


async def _latency_level(
    base: str, token: str, paths: dict[str, str], clients: int, config: ServiceBenchConfig
) -> dict[str, dict[str, Any]]:
    # aiohttp, not httpx: on 2 shared cores httpx's client spent about twice the API's CPU,
    # so the latencies measured mostly the load generator.
    async with api_client(base, token, clients, config.request_timeout_s) as client:
        out: dict[str, dict[str, Any]] = {}
        drain_s = 2 * config.request_timeout_s
        for name, path in paths.items():
            if not await _drain(client, paths["run"], drain_s):
                # Still stalled by the last endpoint's requests: record, do not wait forever.
                out[name] = {
                    "p50_ms": None,
                    "p99_ms": None,
                    "requests": 0,
                    "errors": 0,
                    "error_kinds": {"api_stalled": 1},
                    "first_error": f"the API did not answer GET {paths['run']} in {drain_s} s",
                    "rps": 0.0,
                }
                continue
            out[name] = await _hammer(
                client, path, clients, config.requests_per_client, config.latency_budget_s
            )
        return out


def measure_latency(
    base: str, token: str, paths: dict[str, str], config: ServiceBenchConfig
) -> dict[str, dict[str, dict[str, float]]]:
    return {
        str(c): asyncio.run(_latency_level(base, token, paths, c, config)) for c in config.clients
    }


# --- throughput and open loop ---


async def _throughput(
    base: str,
    token: str,
    paths: list[str],
    config: ServiceBenchConfig,
    api_cpu_s: Callable[[], float] | None,
) -> dict[str, Any]:
    """`throughput_clients` clients in a closed loop for `throughput_s`, each cycling through
    `paths` (started at different offsets): answered GETs per second, whatever the latency.
    ``api_cpu_s``: the API's CPU seconds so far, read at both ends of the timed loop."""
    clients = config.throughput_clients
    ok = 0
    errors: Counter[str] = Counter()
    async with api_client(base, token, clients, config.request_timeout_s) as client:

        async def one_client(first: int, until: float, count: bool) -> None:
            nonlocal ok
            i = first
            while time.perf_counter() < until:
                try:
                    async with client.get(paths[i % len(paths)]) as r:
                        await r.read()
                        status = r.status
                except (aiohttp.ClientError, TimeoutError) as exc:
                    errors[type(exc).__name__] += count
                    continue
                finally:
                    i += 1
                if status == 200:
                    ok += count
                else:
                    errors[str(status)] += count

        warm_until = time.perf_counter() + 1.0  # open the connections, warm the pool
        await asyncio.gather(*(one_client(c, warm_until, False) for c in range(clients)))
        cpu0 = api_cpu_s() if api_cpu_s else None
        t0 = time.perf_counter()
        until = t0 + config.throughput_s
        await asyncio.gather(*(one_client(c, until, True) for c in range(clients)))
        elapsed = time.perf_counter() - t0
        cpu = api_cpu_s() - cpu0 if api_cpu_s and cpu0 is not None else None
    return {
        "clients": clients,
        "seconds": elapsed,
        "paths": paths,
        "requests": ok,
        "gets_per_s": ok / elapsed,
        # What the API's processes spent per answered GET, and so how many a process would
        # answer with a core of its own (here the load generator and the database share them).
        "api_cpu_s": cpu,
        "api_cpu_ms_per_get": 1000.0 * cpu / ok if cpu and ok else None,
        "gets_per_api_cpu_s": ok / cpu if cpu else None,
        "errors": sum(errors.values()),
        "error_kinds": {k: v for k, v in errors.items() if v},
    }


def measure_throughput(
    base: str,
    token: str,
    paths: list[str],
    config: ServiceBenchConfig,
    api_cpu_s: Callable[[], float] | None = None,
) -> dict[str, Any]:
    return asyncio.run(_throughput(base, token, paths, config, api_cpu_s))


def measure_open_loop(
    base: str, token: str, paths: list[str], config: ServiceBenchConfig
) -> dict[str, Any]:
    """`open_loop_clients` dashboards polling `paths` at `open_loop_hz` each."""
    return asyncio.run(
        open_loop(
            base,
            token,
            paths,
            clients=config.open_loop_clients,
            rate_hz=config.open_loop_hz,
            seconds=config.open_loop_s,
            timeout_s=config.request_timeout_s,
        )
    )
