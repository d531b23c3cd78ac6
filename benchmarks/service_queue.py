"""`bench service` 3 and 4: queue overhead per trial and batch throughput."""

from __future__ import annotations

import time
from datetime import UTC, datetime
from typing import Any

import httpx
import numpy as np

from benchmarks.service_stack import (
    API,
    ServiceBenchConfig,
)
from services.processes import LoggedProcess

# --- 3./4. queue ---


def _parse_time(text: str) -> float:
    dt = datetime.fromisoformat(text)
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return dt.timestamp()


def _post_process(client: httpx.Client, trial_id: int) -> tuple[int, float]:
    t0 = time.time()
    r = client.post(f"{API}/trials/{trial_id}/process", json={"pose": {"model": "stub"}})
    if r.status_code != 202:
        raise RuntimeError(f"process trial {trial_id}: {r.status_code} {r.text[:500]}")
    return r.json()["id"], t0


def _wait_runs(
    client: httpx.Client, run_ids: list[int], timeout_s: float, worker: LoggedProcess
) -> dict[int, dict]:
    deadline = time.monotonic() + timeout_s
    done: dict[int, dict] = {}
    while time.monotonic() < deadline:
        for run_id in run_ids:
            if run_id in done:
                continue
            run = client.get(f"{API}/runs/{run_id}").raise_for_status().json()
            if run["status"] == "failed":
                raise RuntimeError(
                    f"run {run_id} failed: {run['error_type']}: {run['error_message']}"
                )
            if run["status"] == "done":
                done[run_id] = run
        if len(done) == len(run_ids):
            return done
        worker.check_alive("the worker")
        time.sleep(0.25)
    raise RuntimeError(f"runs {sorted(set(run_ids) - set(done))} not done after {timeout_s} s")


def measure_overhead(
    client: httpx.Client, trial_ids: list[int], worker: LoggedProcess, config: ServiceBenchConfig
) -> dict[str, Any]:
    """One trial at a time, so each measures the queue alone, not waiting behind another."""
    detail = []
    for trial_id in trial_ids:
        run_id, t0 = _post_process(client, trial_id)
        run = _wait_runs(client, [run_id], config.timeout_s, worker)[run_id]
        wall = _parse_time(run["finished_at"]) - t0
        steps = sum(s["seconds"] or 0.0 for s in run["steps"])
        detail.append(
            {
                "trial_id": trial_id,
                "run_id": run_id,
                "wall_s": wall,
                "steps_s": steps,
                "overhead_s": wall - steps,
                "steps": {s["name"]: s["seconds"] for s in run["steps"]},
            }
        )
    per_trial = [d["overhead_s"] for d in detail]
    return {
        "mean": float(np.mean(per_trial)),
        "per_trial": per_trial,
        "overhead_fraction": sum(per_trial) / sum(d["wall_s"] for d in detail),
        "detail": detail,
    }


def measure_batch(
    client: httpx.Client, trial_ids: list[int], worker: LoggedProcess, config: ServiceBenchConfig
) -> dict[str, float]:
    t0 = time.time()
    run_ids = [_post_process(client, t)[0] for t in trial_ids]
    runs = _wait_runs(client, run_ids, config.timeout_s, worker)
    end = max(_parse_time(r["finished_at"]) for r in runs.values())
    seconds = end - t0
    return {
        "trials": len(trial_ids),
        "seconds": seconds,
        "trials_per_min": len(trial_ids) * 60.0 / seconds,
    }
