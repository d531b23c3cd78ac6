"""The server stack: PostgreSQL and a Redis of the test's own (a free port, AOF in tmp_path),
restarted while a run is in the middle of a step and others are queued behind it."""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator

import pytest
from redis import Redis
from sqlalchemy import select

from benchmarks.fault_stack import PrivateRedis
from services.db.engine import session_scope
from services.db.enums import RunStatus, StepName, StepStatus, TrialKind
from services.db.tables import Run, RunStep, Trial
from services.worker.app import WorkerSettings, celery_config
from tests.scratch_db import scratch_database
from tests.services.worker import scene
from tests.services.worker.conftest import (
    VISIBILITY_TIMEOUT_S,
    Stack,
    artifact_rows,
    make_stack,
    start_stack,
    wait_for,
    wait_runs,
)

#: kombu's own lifetime of the sweep's lock
KOMBU_MUTEX_EXPIRE_S = 300

pytestmark = [
    pytest.mark.slow,
    pytest.mark.integration,
    pytest.mark.skipif(shutil.which("redis-server") is None, reason="needs redis-server"),
]


@pytest.fixture(scope="module")
def redis_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Stack, PrivateRedis]]:
    tmp = tmp_path_factory.mktemp("server")
    redis = PrivateRedis(tmp, fsync_always=True)
    redis.start()
    try:
        with scratch_database("postgresql", directory=tmp) as url:
            settings, store = make_stack(tmp, url, redis_url=redis.url)
            stack = start_stack(settings, store, tmp)
            try:
                yield stack, redis
            finally:
                stack.worker.stop()
    finally:
        redis.stop()


def test_a_redis_restart_mid_run_loses_no_queued_work(
    redis_stack: tuple[Stack, PrivateRedis],
) -> None:
    stack, redis = redis_stack
    ids = scene.make_session(
        stack.url,
        stack.store,
        stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "long": (TrialKind.DYNAMIC, "sit_to_stand", 10.0),
            "jump": (TrialKind.DYNAMIC, "drop_jump", None),
        },
    )
    # One run at a time, as the API sends them; the dynamic runs' IK waits for the static run.
    for name in ("long", "jump", "static"):
        stack.dispatcher.enqueue_run(ids.trials[name].run_id)
    long_run = ids.trials["long"].run_id

    def ik_running() -> bool:
        with session_scope(stack.url) as db:
            step = db.scalar(
                select(RunStep).where(RunStep.run_id == long_run, RunStep.name == StepName.IK)
            )
            return step.status == StepStatus.RUNNING

    wait_for(ik_running, 60, "the long trial's IK to start", stack.worker)
    redis.shutdown()
    with session_scope(stack.url) as db:
        pending = [r.id for r in db.scalars(select(Run)) if r.status != RunStatus.DONE]
    assert long_run in pending
    time.sleep(1.0)
    redis.start()
    # The worst case of the race: the worker's sweep took its lock just before the shutdown,
    # so the lock outlives the connection that would have released it.
    worker = WorkerSettings(visibility_timeout_s=VISIBILITY_TIMEOUT_S)
    options = celery_config(stack.settings, worker)["broker_transport_options"]
    expire_s = options.get("unacked_mutex_expire", KOMBU_MUTEX_EXPIRE_S)
    client = Redis.from_url(redis.url)
    try:
        client.set("unacked_mutex", "lost-with-the-connection", ex=expire_s)
    finally:
        client.close()

    run_ids = [t.run_id for t in ids.trials.values()]
    wait_runs(stack, run_ids, timeout_s=90)
    with session_scope(stack.url) as db:
        for run_id in run_ids:
            run = db.get_one(Run, run_id)
            assert run.status == RunStatus.DONE, (run_id, run.error_type, run.error_message)
            assert all(s.status == StepStatus.DONE for s in run.steps)
    for run_id in run_ids:
        keys = [r[2] for r in artifact_rows(stack.url, run_id)]
        assert len(keys) == len(set(keys))
        for key in keys:
            assert stack.store.exists(key)

    # The same dispatcher (the API's) still sends after the restart.
    with session_scope(stack.url) as db:
        again = scene.queue_run(db, db.get_one(Trial, ids.trials["jump"].trial_id)).id
    stack.dispatcher.enqueue_run(again)
    wait_runs(stack, [again], timeout_s=60)
    with session_scope(stack.url) as db:
        assert db.get_one(Run, again).status == RunStatus.DONE
