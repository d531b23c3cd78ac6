"""Open-loop load: ``clients`` dashboards each polling one GET every ``1 / rate_hz`` seconds.

Unlike a closed loop (a client sends its next request when the last one is answered), each
client's requests leave on a fixed schedule whether or not the API keeps up, as browsers
polling on a timer do, so a slow API shows as growing latency and not as a lower request rate.
Clients start spread over the first period; with several paths, client ``i`` polls path
``i % len(paths)`` (a lab's dashboards watching different runs). Latency is measured from the
scheduled send time, so time a request spent waiting for a free connection counts too.

Run: ``python -m benchmarks.open_loop --base http://127.0.0.1:8000 --token mf_... \\
--path /api/v1/runs/1 [--path ...] [--clients 200] [--rate-hz 1] [--seconds 20]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time
from collections import Counter
from collections.abc import Sequence
from typing import Any

import aiohttp
import numpy as np


async def _client(
    session: aiohttp.ClientSession,
    path: str,
    first_s: float,
    period_s: float,
    end_s: float,
    latencies: list[float],
    errors: Counter[str],
) -> None:
    loop = asyncio.get_running_loop()
    due = first_s
    while due < end_s:
        await asyncio.sleep(max(0.0, due - loop.time()))
        try:
            async with session.get(path) as r:
                await r.read()
                if r.status == 200:
                    latencies.append(loop.time() - due)
                else:
                    errors[str(r.status)] += 1
        except (aiohttp.ClientError, TimeoutError) as exc:
            errors[type(exc).__name__] += 1
        due += period_s
        if loop.time() > due:  # fell a whole period behind: that send counts as missed
            missed = int((loop.time() - due) // period_s) + 1
            errors["missed_schedule"] += missed
            due += missed * period_s


def api_client(base: str, token: str, clients: int, timeout_s: float) -> aiohttp.ClientSession:
    """The load generator's session: ``clients`` kept-alive connections, the bearer token,
    ``timeout_s`` per request."""
    return aiohttp.ClientSession(
        base_url=base,
        headers={"Authorization": f"Bearer {token}"},
        connector=aiohttp.TCPConnector(limit=clients, keepalive_timeout=120),
        timeout=aiohttp.ClientTimeout(total=timeout_s),
    )


async def open_loop(
    base: str,
    token: str,
    paths: str | Sequence[str],
    clients: int = 200,
    rate_hz: float = 1.0,
    seconds: float = 20.0,
    warmup_s: float = 3.0,
    timeout_s: float = 10.0,
) -> dict[str, Any]:
    """p50/p99 (ms) of the 200 answers after ``warmup_s``, errors by kind, achieved rate."""
    paths = [paths] if isinstance(paths, str) else list(paths)
    if not paths or clients < 1 or rate_hz <= 0:
        raise ValueError("open_loop needs a path, at least one client and a positive rate")
    period = 1.0 / rate_hz
    async with api_client(base, token, clients, timeout_s) as session:
        loop = asyncio.get_running_loop()
        start = loop.time()
        warm: list[float] = []
        warm_errors: Counter[str] = Counter()
        measured: list[float] = []
        errors: Counter[str] = Counter()
        plan = [(paths[i % len(paths)], i * period / clients) for i in range(clients)]
        await asyncio.gather(
            *(
                _client(session, path, start + o, period, start + warmup_s, warm, warm_errors)
                for path, o in plan
            )
        )
        t0 = loop.time()
        await asyncio.gather(
            *(
                _client(session, path, t0 + o, period, t0 + seconds, measured, errors)
                for path, o in plan
            )
        )
        elapsed = loop.time() - t0
    lat = np.asarray(measured) * 1e3
    return {
        "clients": clients,
        "rate_hz_per_client": rate_hz,
        "seconds": seconds,
        "paths": paths,
        "offered_rps": clients * rate_hz,
        "achieved_rps": len(measured) / elapsed,
        "p50_ms": float(np.percentile(lat, 50)) if lat.size else None,
        "p99_ms": float(np.percentile(lat, 99)) if lat.size else None,
        "max_ms": float(lat.max()) if lat.size else None,
        "requests": int(lat.size),
        # failed requests; "missed_schedule" (sends skipped because the client was still waiting
        # a whole period for an answer) is the API not keeping up, not an error it returned
        "errors": sum(v for k, v in errors.items() if k != "missed_schedule"),
        "missed_sends": errors.get("missed_schedule", 0),
        "error_kinds": dict(errors),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True)
    parser.add_argument("--token", required=True)
    parser.add_argument("--path", required=True, action="append", help="repeat to mix paths")
    parser.add_argument("--clients", type=int, default=200)
    parser.add_argument("--rate-hz", type=float, default=1.0)
    parser.add_argument("--seconds", type=float, default=20.0)
    args = parser.parse_args()
    started = time.perf_counter()
    result = asyncio.run(
        open_loop(args.base, args.token, args.path, args.clients, args.rate_hz, args.seconds)
    )
    result["wall_s"] = time.perf_counter() - started
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
