"""Queue overhead per trial alone, against Redis or the embedded SQLite broker.

`bench service` measures it on the embedded broker among much else; this runs only that part
(a scratch SQLite database, the API and one `celery worker --concurrency 1`, a static trial and
then dynamic ones processed one at a time) on the broker given, and prints each trial's wall
time from `POST /process` to the run's `finished_at`, its steps' seconds, and the difference.

Run: ``python -m benchmarks.queue_overhead [--redis redis://127.0.0.1:6379/11] [--trials 3]``
(use a Redis database index nobody else uses: the worker's queues live there).
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import tempfile
from pathlib import Path

import httpx

from benchmarks.service_queue import measure_overhead
from benchmarks.service_stack import ServiceBenchConfig, seed_stack, start_api, start_worker


def main() -> None:
    from services.db.engine import dispose_engines
    from services.db.migrate import upgrade_head
    from services.settings import Settings
    from services.worker.embedded import worker_env

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--redis", default=None, help="Redis URL; default: the SQLite broker")
    parser.add_argument("--trials", type=int, default=3)
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="markerflow-queue-overhead-"))
    procs = []
    try:
        url = f"sqlite:///{tmp / 'data' / 'markerflow.db'}"
        secret = secrets.token_urlsafe(32)
        settings = Settings(
            data_dir=tmp / "data", database_url=url, redis_url=args.redis, secret_key=secret
        )
        settings.ensure_dirs()
        upgrade_head(url)
        config = ServiceBenchConfig(overhead_trials=args.trials, batch_trials=1, seed_sessions=0)
        seeded = seed_stack(url, settings, config, tmp)
        dispose_engines(url)
        extra = {
            "MARKERFLOW_SECRET_KEY": secret,
            "MARKERFLOW_DEFAULT_POSE": "stub",
            "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
        }
        if args.redis:
            extra["MARKERFLOW_REDIS_URL"] = args.redis
        saved = dict(os.environ)
        try:  # worker_env starts from os.environ: give it ours without MARKERFLOW_* leftovers
            os.environ.clear()
            os.environ.update({k: v for k, v in saved.items() if not k.startswith("MARKERFLOW_")})
            env = worker_env(settings, extra)
        finally:
            os.environ.clear()
            os.environ.update(saved)
        api, base = start_api(env, tmp)
        procs.append(api)
        worker = start_worker(settings, env, tmp, 1)
        procs.append(worker)
        headers = {"Authorization": f"Bearer {seeded.token}"}
        with httpx.Client(base_url=base, headers=headers, timeout=60.0) as client:
            trials = [seeded.static_trial, *seeded.dynamic_trials][: args.trials]
            result = measure_overhead(client, trials, worker, config)
        result["broker"] = "redis" if args.redis else "embedded SQLite"
        result["load_avg"] = os.getloadavg()
        print(json.dumps(result, indent=2))
    finally:
        for proc in reversed(procs):
            proc.stop()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
