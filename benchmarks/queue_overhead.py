"""Queue overhead per trial alone, against Redis, the embedded SQLite broker, or both.

`bench service` measures it on the embedded broker among much else; this runs only that part,
on a stack of its own per broker (a scratch SQLite database, the API and one `celery worker
--concurrency 1`, a static trial and then dynamic ones processed one at a time), and reports
each trial's wall time from `POST /process` to the run's `finished_at`, its steps' seconds, and
the difference (`benchmarks.service_queue.measure_overhead`'s schema).

Run: ``python -m benchmarks.queue_overhead [--redis redis://127.0.0.1:6379/11] [--trials 3]``
(the SQLite broker; with ``--redis``, Redis instead; ``--both``: each in turn). Use a Redis
database index nobody else uses: the worker's queues live there. What an earlier run left in
them is dropped before the worker starts, and a run refuses to start while another client is
waiting on those queues (an orphaned worker would take some of the trials).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path
from typing import Any

import httpx

from benchmarks.service_queue import measure_overhead
from benchmarks.service_stack import (
    Progress,
    ServiceBenchConfig,
    seed_stack,
    start_api,
    start_worker,
)
from services.processes import LoggedProcess
from services.worker.queues import Queue

EMBEDDED = "embedded"
REDIS = "redis"
#: Redis commands a kombu consumer waits in (the worker's main process polls its queues).
CONSUMER_COMMANDS = frozenset({"brpop", "blpop", "bzpopmin"})


class RedisInUseError(RuntimeError):
    """Another client consumes from the Redis database the benchmark would use."""


def redis_unreachable(url: str) -> str | None:
    """Why Redis at `url` cannot be used, or None when it answers."""
    try:
        import redis
    except ImportError:
        return "the redis client is not installed"
    try:
        client = redis.Redis.from_url(url, socket_connect_timeout=2.0, socket_timeout=2.0)
        client.ping()
        client.close()
    except redis.RedisError as exc:
        return f"Redis at {url} does not answer: {exc}"
    return None


def take_over_redis(url: str) -> int:
    """Make the Redis database at `url` ours: RedisInUseError when some other client waits on
    a queue there; else drop every message in the worker's queues, and the unacked ones a
    worker would restore into them (a killed run's). Returns how many were dropped."""
    import redis
    from kombu import Connection

    client = redis.Redis.from_url(url, socket_connect_timeout=2.0, socket_timeout=5.0)
    try:
        db = client.connection_pool.connection_kwargs.get("db", 0)
        waiting = [
            c
            for c in client.client_list()
            if int(c.get("db", -1)) == db and c.get("cmd") in CONSUMER_COMMANDS
        ]
    finally:
        client.close()
    if waiting:
        addrs = ", ".join(c.get("addr", "?") for c in waiting)
        raise RedisInUseError(
            f"{len(waiting)} client(s) already consume from {url} ({addrs}): an orphaned "
            "worker? stop it, or use another database index"
        )
    with Connection(url) as conn:
        channel = conn.default_channel
        dropped = sum(channel.queue_purge(q.value) or 0 for q in Queue)
        dropped += channel.client.hlen(channel.unacked_key)
        channel.client.delete(channel.unacked_key, channel.unacked_index_key)
    return dropped


def _clean_env(settings: Any, extra: dict[str, str]) -> dict[str, str]:
    from services.worker.embedded import worker_env

    saved = dict(os.environ)
    try:  # worker_env starts from os.environ: give it ours without MARKERFLOW_* leftovers
        os.environ.clear()
        os.environ.update({k: v for k, v in saved.items() if not k.startswith("MARKERFLOW_")})
        return worker_env(settings, extra)
    finally:
        os.environ.clear()
        os.environ.update(saved)


def measure_broker(
    redis_url: str | None, config: ServiceBenchConfig, progress: Progress | None = None
) -> dict[str, Any]:
    """The queue overhead of `config.overhead_trials` trials (the static one, then dynamic
    ones) on a fresh stack whose broker and results are Redis at `redis_url`, or the embedded
    SQLite ones when it is None. `measure_overhead`'s dict, plus `broker`, `load_avg` (the
    machine's 1, 5 and 15 min load averages when it ended) and `stale_dropped` (messages an
    earlier run left in Redis, see `take_over_redis`)."""
    from services.db.engine import dispose_engines
    from services.db.migrate import upgrade_head
    from services.settings import Settings

    say = progress or (lambda _msg: None)
    tmp = Path(tempfile.mkdtemp(prefix="markerflow-queue-overhead-"))
    procs: list[LoggedProcess] = []
    try:
        url = f"sqlite:///{tmp / 'data' / 'markerflow.db'}"
        secret = secrets.token_urlsafe(32)
        settings = Settings(
            data_dir=tmp / "data", database_url=url, redis_url=redis_url, secret_key=secret
        )
        settings.ensure_dirs()
        upgrade_head(url)
        seeded = seed_stack(url, settings, config, tmp)
        dispose_engines(url)
        extra = {
            "MARKERFLOW_SECRET_KEY": secret,
            "MARKERFLOW_DEFAULT_POSE": "stub",
            "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
            **config.env,
        }
        if redis_url:
            extra["MARKERFLOW_REDIS_URL"] = redis_url
        env = _clean_env(settings, extra)
        broker = REDIS if redis_url else EMBEDDED
        stale = take_over_redis(redis_url) if redis_url else 0
        if stale:
            say(f"queue overhead on the {broker} broker: dropped {stale} stale message(s)")
        say(f"queue overhead on the {broker} broker: starting the API and a worker")
        api, base = start_api(env, tmp)
        procs.append(api)
        worker = start_worker(settings, env, tmp, 1)
        procs.append(worker)
        headers = {"Authorization": f"Bearer {seeded.token}"}
        trials = [seeded.static_trial, *seeded.dynamic_trials][: max(1, config.overhead_trials)]
        say(f"queue overhead on the {broker} broker: {len(trials)} trial(s), one at a time")
        with httpx.Client(base_url=base, headers=headers, timeout=60.0) as client:
            result = measure_overhead(client, trials, worker, config)
        result["broker"] = "redis" if redis_url else "embedded SQLite"
        result["stale_dropped"] = stale
        result["load_avg"] = list(os.getloadavg())
        return result
    finally:
        for proc in reversed(procs):
            proc.stop()
        shutil.rmtree(tmp, ignore_errors=True)


def measure_brokers(
    config: ServiceBenchConfig, redis_url: str | None, progress: Progress | None = None
) -> dict[str, dict[str, Any]]:
    """{"embedded": ..., "redis": ...}: `measure_broker` on each, one after the other. The
    "redis" entry is {"skipped": why} when `redis_url` is None or Redis does not answer
    there; use a database index nobody else uses."""
    out: dict[str, dict[str, Any]] = {EMBEDDED: measure_broker(None, config, progress)}
    why = "no Redis URL given" if redis_url is None else redis_unreachable(redis_url)
    out[REDIS] = {"skipped": why} if why else measure_broker(redis_url, config, progress)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--redis", default=None, help="Redis URL; default: the SQLite broker")
    parser.add_argument("--both", action="store_true", help="the SQLite broker, then --redis")
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args()
    config = ServiceBenchConfig(overhead_trials=args.trials, batch_trials=1, seed_sessions=0)
    if args.both:
        result: dict[str, Any] = measure_brokers(config, args.redis)
    else:
        result = measure_broker(args.redis, config)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
