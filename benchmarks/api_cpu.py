"""CPU per GET of the routes dashboards poll, in-process: the app (as `bench service` seeds and
serves it) is called directly as an ASGI app, one request at a time, so what is timed is the
API's own work (routing, dependencies, queries, serialisation), with no HTTP server or load
generator sharing the cores. Threads the app hops to count too (process CPU time).

Run: ``python -m benchmarks.api_cpu [--postgres SERVER_URL] [--requests 400] [--profile
ROUTE]``; `--profile` prints cProfile's top functions for that route (and runs every query
on the event loop's thread, where cProfile sees it, PostgreSQL's too).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import shutil
import statistics
import tempfile
import time
from collections.abc import Awaitable, Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from benchmarks.service_stack import API, ServiceBenchConfig, prepare_stack, scratch_postgres

Call = Callable[[], Awaitable[tuple[int, bytes]]]


def asgi_get(app: Any, path: str, token: str) -> Call:
    """One GET of `path` straight into the ASGI app: (status, body)."""
    raw_path, _, query = path.partition("?")
    headers = [
        (b"host", b"127.0.0.1"),
        (b"authorization", f"Bearer {token}".encode()),
        (b"accept", b"*/*"),
    ]

    async def call() -> tuple[int, bytes]:
        scope = {
            "type": "http",
            "asgi": {"version": "3.0"},
            "http_version": "1.1",
            "method": "GET",
            "scheme": "http",
            "path": raw_path,
            "raw_path": raw_path.encode(),
            "query_string": query.encode(),
            "root_path": "",
            "headers": headers,
            "client": ("127.0.0.1", 50000),
            "server": ("127.0.0.1", 8000),
            "state": {},
        }
        sent: list[dict[str, Any]] = []

        async def receive() -> dict[str, Any]:
            return {"type": "http.request", "body": b"", "more_body": False}

        async def send(message: dict[str, Any]) -> None:
            sent.append(message)

        await app(scope, receive, send)
        status = next(m["status"] for m in sent if m["type"] == "http.response.start")
        body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
        return status, body

    return call


async def cpu_per_get(call: Call, requests: int, blocks: int = 10) -> dict[str, float]:
    """CPU and wall ms per GET, one GET after another (after a warm-up), over `blocks` blocks
    of `requests / blocks` GETs: the median block's, and the best block's CPU (the least
    disturbed by whatever else shares the cores)."""
    for _ in range(20):
        status, body = await call()
        if status != 200:
            raise RuntimeError(f"GET answered {status}: {body[:300]!r}")
    per_block = max(1, requests // blocks)
    cpu_ms: list[float] = []
    wall_ms: list[float] = []
    for _ in range(blocks):
        cpu0, wall0 = time.process_time(), time.perf_counter()
        for _ in range(per_block):
            await call()
        cpu_ms.append((time.process_time() - cpu0) / per_block * 1e3)
        wall_ms.append((time.perf_counter() - wall0) / per_block * 1e3)
    return {
        "cpu_ms": statistics.median(cpu_ms),
        "cpu_ms_best": min(cpu_ms),
        "wall_ms": statistics.median(wall_ms),
    }


def routes(seeded: Any) -> dict[str, str]:
    return {
        "run": f"{API}/runs/{seeded.any_run}",
        "sessions": f"{API}/sessions",
        "trial_runs": f"{API}/trials/{seeded.any_trial}/runs",
        "users_me": f"{API}/users/me",
    }


async def _measure(app: Any, token: str, paths: dict[str, str], args: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    async with app.router.lifespan_context(app):
        for name, path in paths.items():
            call = asgi_get(app, path, token)
            out[name] = await cpu_per_get(call, args.requests)
            out[name]["body_bytes"] = len((await call())[1])
        if args.profile:
            call = asgi_get(app, paths[args.profile], token)
            profile = cProfile.Profile()
            profile.enable()
            for _ in range(args.requests):
                await call()
            profile.disable()
            stats = pstats.Stats(profile).sort_stats(args.sort)
            stats.print_stats(args.top)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--postgres", default=None, metavar="SERVER_URL")
    parser.add_argument("--requests", type=int, default=400)
    parser.add_argument("--profile", default=None, help="a route name to profile")
    parser.add_argument("--sort", default="cumulative")
    parser.add_argument("--top", type=int, default=40)
    args = parser.parse_args()

    import uvloop

    from services.api.app import create_app
    from services.queue_contract import RecordingDispatcher

    if args.profile:  # every query on this thread too, so that the profile shows them
        from services.api import deps, polled_reads

        deps.reads_on_loop = polled_reads.reads_on_loop = lambda _settings: True

    with ExitStack() as scratch:
        tmp = Path(tempfile.mkdtemp(prefix="markerflow-api-cpu-"))
        scratch.callback(shutil.rmtree, tmp, ignore_errors=True)
        url = scratch.enter_context(scratch_postgres(args.postgres)) if args.postgres else None
        stack = prepare_stack(ServiceBenchConfig.quick_config(), tmp, url, lambda _m: None)
        app = create_app(stack.settings, dispatcher=RecordingDispatcher(), warm=True)
        paths = routes(stack.seeded)
        result = uvloop.run(_measure(app, stack.seeded.token, paths, args))
        from services.db.engine import dispose_engines

        dispose_engines(stack.url)
    print(json.dumps({"database": stack.url.split(":", 1)[0], **result}, indent=2))


if __name__ == "__main__":
    main()
