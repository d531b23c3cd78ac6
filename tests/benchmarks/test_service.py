"""`markerflow bench service` smoke run: the whole stack with tiny counts."""

from __future__ import annotations

import math
import os

from benchmarks.service import run, summary
from benchmarks.service_stack import ENDPOINTS, MB, ServiceBenchConfig


def _positive(x: float) -> bool:
    return math.isfinite(x) and x > 0


def test_service_benchmark_smoke() -> None:
    config = ServiceBenchConfig(
        clients=(2, 4),
        requests_per_client=3,
        upload_bytes=3 * MB,
        overhead_trials=1,
        batch_trials=1,
        seed_sessions=1,
        duration_s=1.5,
        timeout_s=180.0,
        throughput_clients=4,
        throughput_s=1.0,
        open_loop_clients=4,
        open_loop_hz=2.0,
        open_loop_s=2.0,
    )
    result = run(config)

    assert set(result["latency_by_api_processes"]) == {"1", "2"}
    assert result["latency"] == result["latency_by_api_processes"]["1"]
    for latency in result["latency_by_api_processes"].values():
        assert set(latency) == {"2", "4"}
        for level in latency.values():
            assert set(level) == set(ENDPOINTS)
            for v in level.values():
                assert v["errors"] == 0, v
                assert _positive(v["p50_ms"]) and _positive(v["p99_ms"])
                assert v["p99_ms"] >= v["p50_ms"]

    assert result["throughput"] == result["throughput_by_api_processes"]["1"]
    assert result["open_loop"] == result["open_loop_by_api_processes"]["1"]
    for n, t in result["throughput_by_api_processes"].items():
        assert t["errors"] == 0 and _positive(t["gets_per_s"]), t
        assert t["gets_per_s_per_process"] == t["gets_per_s"] / int(n)
        cores = os.cpu_count() or 1
        assert _positive(t["api_cpu_s"]) and t["api_cpu_s"] <= cores * t["seconds"] + 1
        assert t["gets_per_api_cpu_s"] == t["requests"] / t["api_cpu_s"]
        assert "health" not in " ".join(t["paths"])  # DB-backed endpoints only
    for o in result["open_loop_by_api_processes"].values():
        assert o["errors"] == 0 and o["requests"] > 0, o
        assert o["clients"] == 4 and _positive(o["p50_ms"]) and o["p99_ms"] >= o["p50_ms"]

    up = result["upload"]
    assert up["bytes"] >= 3 * MB
    assert _positive(up["seconds"]) and _positive(up["mb_per_s"])
    assert math.isfinite(up["api_peak_rss_growth_mb"])
    assert up["api_peak_rss_growth_mb"] < 100  # streamed, never held whole

    q = result["queue_overhead_s"]
    assert len(q["per_trial"]) == 1
    assert all(math.isfinite(x) for x in q["per_trial"]) and math.isfinite(q["mean"])
    assert q["detail"][0]["steps_s"] > 0 and q["detail"][0]["wall_s"] > q["detail"][0]["steps_s"]

    b = result["batch"]
    assert _positive(b["workers_1"]["trials_per_min"])
    assert _positive(b["workers_2"]["trials_per_min"])
    assert _positive(b["speedup"])

    text = summary(result)
    assert "trials/min" in text and "MB/s" in text and "p99" in text
    assert "2 API processes" in text
    assert "closed loop GETs/s" in text and "open loop" in text
