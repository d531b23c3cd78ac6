"""Faults on a live `markerflow serve` (its own, in a scratch data dir): the worker killed
with -9 mid-step comes back by itself and the run finishes, counting the retry, with the
embedded broker and with Redis (whose visibility timeout, an hour, must not be what brings
the task back); serve killed mid-upload leaves nothing half-written and the upload can be
retried."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import redis

from benchmarks.fault_stack import ServeStack
from benchmarks.faults import api_kill_mid_upload, redis_worker_kill, scene, worker_kill

pytestmark = pytest.mark.slow

#: The issue's bound from the kill to the run done, on an idle machine. Ours are shared by
#: several test runs at once; a restarted worker alone can take 50 s to import, so the test
#: allows more and the benchmark reports the real figure.
RECOVERY_S = 60.0
SHARED_MACHINE_SLACK_S = 120.0
#: The real Redis, in a database of this test's own (serve's queues have fixed names).
REDIS_URL = "redis://127.0.0.1:6379/8"


@pytest.fixture(scope="module")
def fault_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return scene(tmp_path_factory.mktemp("fault_scene"))


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[ServeStack]:
    serve = ServeStack(tmp_path / "stack")
    serve.start()
    try:
        yield serve
    finally:
        serve.stop()


def test_worker_kill9_mid_step_recovers_by_itself(stack: ServeStack, fault_scene: Path) -> None:
    result = worker_kill(stack, fault_scene, child=False)
    assert result["run_status"] == "done", result
    assert result["runs_lost"] == 0 and result["runs_duplicated"] == 0, result
    assert result["recovery_s"] <= RECOVERY_S + SHARED_MACHINE_SLACK_S, result
    assert result["pose_attempts"] >= 2, result  # the redelivery counted
    health = result["health_after"]
    assert health["alive"] is True and "1 restart" in health["detail"], health


def test_serve_kill9_mid_upload_leaves_nothing_and_the_upload_retries(
    stack: ServeStack, fault_scene: Path
) -> None:
    result = api_kill_mid_upload(stack, fault_scene)
    assert result["upload_rows_after_kill"] == 0, result
    assert result["partial_files_after_restart"] == [], result
    assert result["retry_kind"] == "video" and result["upload_rows_after_retry"] == 1, result


@pytest.fixture
def redis_db() -> Iterator[str]:
    client = redis.Redis.from_url(REDIS_URL)
    try:
        client.ping()
    except redis.ConnectionError:
        pytest.skip("needs the Redis at 127.0.0.1:6379")
    client.flushdb()
    try:
        yield REDIS_URL
    finally:
        client.flushdb()
        client.close()


def test_redis_worker_kill9_redelivers_its_task_at_once(
    tmp_path: Path, fault_scene: Path, redis_db: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("MARKERFLOW_WORKER_VISIBILITY_TIMEOUT_S", raising=False)
    result = redis_worker_kill(tmp_path, fault_scene, redis_db)
    assert result["run_status"] == "done" and result["runs"] == 2, result
    assert result["runs_lost"] == 0 and result["runs_duplicated"] == 0, result
    assert result["redelivered_at_restart"] == [1], result  # not left to the timeout
    assert result["health_degraded_after_s"] is not None, result
    assert result["recovery_s"] <= RECOVERY_S + SHARED_MACHINE_SLACK_S, result
    assert result["pose_attempts"] >= 2, result
