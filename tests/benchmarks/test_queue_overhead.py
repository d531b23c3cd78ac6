"""`benchmarks.queue_overhead`: one trial on each broker, in the schema `bench service` reports."""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any

import pytest

from benchmarks.fault_stack import PrivateRedis
from benchmarks.queue_overhead import measure_brokers, redis_unreachable
from benchmarks.service_stack import ServiceBenchConfig
from services.processes import free_port

# kombu's SQLAlchemy transport models use a loader SQLAlchemy 2.1 deprecates.
pytestmark = pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy")


def _check(q: dict[str, Any]) -> None:
    assert len(q["per_trial"]) == 1 and len(q["detail"]) == 1
    assert all(math.isfinite(x) for x in q["per_trial"]) and math.isfinite(q["mean"])
    assert 0 < q["overhead_fraction"] < 1
    d = q["detail"][0]
    assert d["steps_s"] > 0 and d["wall_s"] > d["steps_s"]
    assert d["overhead_s"] == pytest.approx(d["wall_s"] - d["steps_s"])
    assert len(q["load_avg"]) == 3


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("redis-server") is None, reason="needs redis-server")
def test_both_brokers_in_one_call(tmp_path: Path) -> None:
    config = ServiceBenchConfig(
        overhead_trials=1, batch_trials=1, seed_sessions=0, duration_s=1.5, timeout_s=180.0
    )
    redis = PrivateRedis(tmp_path)
    redis.start()
    try:
        result = measure_brokers(config, redis.url)
    finally:
        redis.stop()
    assert set(result) == {"embedded", "redis"}
    _check(result["embedded"])
    _check(result["redis"])
    assert result["embedded"]["broker"] == "embedded SQLite"
    assert result["redis"]["broker"] == "redis"


def test_a_redis_that_does_not_answer_is_named_as_the_reason_to_skip() -> None:
    url = f"redis://127.0.0.1:{free_port()}/0"
    why = redis_unreachable(url)
    assert why is not None and url in why
