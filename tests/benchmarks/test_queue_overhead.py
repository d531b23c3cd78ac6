"""`benchmarks.queue_overhead`: one trial on each broker, in the schema `bench service` reports."""

from __future__ import annotations

import math
import shutil
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from benchmarks.fault_stack import PrivateRedis
from benchmarks.queue_overhead import (
    RedisInUseError,
    measure_brokers,
    redis_unreachable,
    take_over_redis,
)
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


@pytest.fixture
def private_redis(tmp_path: Path) -> Iterator[PrivateRedis]:
    redis = PrivateRedis(tmp_path)
    redis.start()
    try:
        yield redis
    finally:
        redis.stop()


@pytest.mark.skipif(shutil.which("redis-server") is None, reason="needs redis-server")
def test_a_killed_runs_messages_are_dropped_before_a_run(private_redis: PrivateRedis) -> None:
    import redis

    url = private_redis.url.removesuffix("/0") + "/14"
    client = redis.Redis.from_url(url)
    client.lpush("cpu", "stale-1", "stale-2")
    client.lpush("pose", "stale-3")
    client.hset("unacked", "tag", "stale-4")
    client.zadd("unacked_index", {"tag": 1.0})
    client.set("someone-elses", "kept")
    assert take_over_redis(url) == 4
    assert client.keys("*") == [b"someone-elses"]
    assert take_over_redis(url) == 0
    client.close()


@pytest.mark.skipif(shutil.which("redis-server") is None, reason="needs redis-server")
def test_a_run_refuses_a_database_another_consumer_waits_on(private_redis: PrivateRedis) -> None:
    import redis

    url = private_redis.url.removesuffix("/0") + "/14"
    orphan = redis.Redis.from_url(url)
    waiting = threading.Thread(target=orphan.brpop, args=(["cpu"], 5), daemon=True)
    waiting.start()
    time.sleep(0.3)  # until its BRPOP blocks
    with pytest.raises(RedisInUseError, match="orphaned worker"):
        take_over_redis(url)
    # The same consumer on another database is no one's business here.
    assert take_over_redis(private_redis.url.removesuffix("/0") + "/13") == 0
    orphan.lpush("cpu", "wake")
    waiting.join(timeout=5)
    orphan.close()
