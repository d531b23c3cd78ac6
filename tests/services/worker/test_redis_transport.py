"""Who holds what on Redis: a worker killed with -9 has its unacked messages redelivered by
`restore_owned` at once, and only its own; a live worker's, or one redelivered and taken by
another worker since, stay where they are. On the real Redis (a database of this file's own)."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import redis
from kombu import Connection, Exchange, Producer, Queue

from services.settings import Settings
from services.worker.app import WorkerSettings, celery_config
from services.worker.embedded import recover_broker
from services.worker.health import QueueProbe
from services.worker.redis_transport import (
    ALIVE_TTL_OPTION,
    OWNER_SUFFIX,
    WORKER_ID_OPTION,
    RedisTransport,
    orphaned,
    restore_owned,
)

pytestmark = pytest.mark.integration

URL = "redis://127.0.0.1:6379/7"
QUEUE = Queue("mf-owner-test", Exchange("mf-owner-test"), routing_key="mf-owner-test")
OWNERS = f"unacked{OWNER_SUFFIX}"

#: Worker "dead": takes one message, then kills itself with -9 (no shutdown restore).
TAKE_AND_DIE = f"""
import os, signal
from kombu import Connection
from services.worker.redis_transport import RedisTransport
options = {{"{WORKER_ID_OPTION}": "dead", "{ALIVE_TTL_OPTION}": 1}}
with Connection("{URL}", transport=RedisTransport, transport_options=options) as conn:
    message = conn.channel().basic_get("{QUEUE.name}", no_ack=False)
    print(message.delivery_tag, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.fixture
def db() -> Iterator[redis.Redis]:
    client = redis.Redis.from_url(URL)
    try:
        client.ping()
    except redis.ConnectionError:
        pytest.skip("needs the Redis at 127.0.0.1:6379")
    client.flushdb()
    try:
        yield client
    finally:
        client.flushdb()
        client.close()


def _connection(worker_id: str) -> Connection:
    return Connection(
        URL,
        transport=RedisTransport,
        transport_options={WORKER_ID_OPTION: worker_id, "visibility_timeout": 3600},
    )


def _publish(conn: Connection, *bodies: str) -> None:
    channel = conn.channel()
    QUEUE(channel).declare()
    producer = Producer(channel, exchange=QUEUE.exchange, routing_key=QUEUE.routing_key)
    for body in bodies:
        producer.publish(body)


def _kill_a_worker_holding_one() -> str:
    done = subprocess.run(
        [sys.executable, "-c", TAKE_AND_DIE], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == -9, done.stderr
    return done.stdout.strip()


def test_a_dead_workers_messages_come_back_and_a_live_ones_stay(
    db: redis.Redis, tmp_path: Path
) -> None:
    probe = QueueProbe(
        Settings(
            data_dir=tmp_path,
            environment="test",
            secret_key="redis-transport-test-secret",
            redis_url=URL,
        )
    )
    with _connection("live") as live:
        _publish(live, "first", "second")
        dead_tag = _kill_a_worker_holding_one()
        held = live.channel().basic_get(QUEUE.name, no_ack=False)
        assert held is not None and held.body == b"second"
        assert db.hget(OWNERS, dead_tag) == b"dead"
        assert db.hget(OWNERS, held.delivery_tag) == b"live"
        assert db.llen(QUEUE.name) == 0 and db.hlen("unacked") == 2

        # The dead worker's heartbeat lapses (1 s here); the live one's does not.
        time.sleep(1.5)
        assert orphaned(db) == {"dead": 1}
        health = probe.worker()  # no supervisor here: only what Redis shows
        assert health.alive is False and "1 task(s) held by 1 worker(s)" in health.detail

        assert restore_owned(URL, {}, "dead") == 1
        assert db.llen(QUEUE.name) == 1 and db.hlen("unacked") == 1
        assert db.hget(OWNERS, dead_tag) is None and db.hexists("unacked", held.delivery_tag)
        assert orphaned(db) == {}
        assert probe.worker().alive is None  # nothing held by the dead: not watched
        again = live.channel().basic_get(QUEUE.name, no_ack=False)
        assert again.body == b"first" and again.headers["redelivered"] is True

        assert restore_owned(URL, {}, "dead") == 0  # nothing twice
        held.ack()
        again.ack()
        assert db.hlen(OWNERS) == 0 and db.hlen("unacked") == 0


def test_a_message_another_worker_took_since_is_not_restored(db: redis.Redis) -> None:
    with _connection("live") as live:
        _publish(live, "only")
        dead_tag = _kill_a_worker_holding_one()
        channel = live.channel()
        # A sweeper's visibility-timeout redelivery, then the live worker takes it: the
        # delivery tag is the same, the owner is not.
        channel.qos.restore_by_tag(dead_tag)
        taken = channel.basic_get(QUEUE.name, no_ack=False)
        assert taken.delivery_tag == dead_tag
        assert db.hget(OWNERS, dead_tag) == b"live"

        assert restore_owned(URL, {}, "dead") == 0
        assert db.llen(QUEUE.name) == 0 and db.hexists("unacked", dead_tag)
        taken.ack()
        assert db.hlen(OWNERS) == 0


def test_serves_supervisor_recovers_by_the_workers_id(db: redis.Redis, tmp_path: Path) -> None:
    settings = Settings(
        data_dir=tmp_path,
        environment="test",
        secret_key="redis-transport-test-secret",
        redis_url=URL,
    )
    options = celery_config(settings, WorkerSettings(instance_id="dead"))[
        "broker_transport_options"
    ]
    assert options[WORKER_ID_OPTION] == "dead"
    with _connection("live") as live:
        _publish(live, "only")
        _kill_a_worker_holding_one()
        assert recover_broker(settings, None) == 0  # no id, nothing known to be dead
        assert recover_broker(settings, "another") == 0
        assert recover_broker(settings, "dead") == 1
        assert db.llen(QUEUE.name) == 1
