"""kombu's Redis transport, changed so that a dead worker's tasks come back at once and a lost
connection does not stop the worker.

Ownership. kombu keeps each taken-but-unacked message in the `unacked` hash (and its take
time in the `unacked_index` zset) and makes it visible again only after the visibility
timeout, which must stay above the longest task (an hour or more): a worker killed with -9
left its run waiting that long. Here each worker also records, in the same pipeline, which
worker took the message (`unacked_owner`: delivery tag -> worker id) and keeps a heartbeat
key alive while it runs. Whoever knows a worker is dead (its supervisor, which saw it exit)
redelivers that worker's messages now with `restore_owned`, and only those: a message
redelivered since and taken by another worker has changed owner (a delivery tag survives
redelivery), and the check and the restore run in one transaction. `orphaned` counts the
messages whose owner's heartbeat has lapsed, for `/health`.

Lost connection. With Celery 5.7 / kombu 5.7, closing the dead channel a second time, and
acking a task that finished after the loss, find the transport torn down and raise
AttributeError, which Celery treats as unrecoverable. Nothing is lost by skipping those: Redis
keeps unacked messages and redelivers them after the visibility timeout, and the redelivered
task finds its step done.

Select it with broker_transport = "services.worker.redis_transport:RedisTransport"; the
transport option `markerflow_worker_id` names the worker (default: one made per process), and
`markerflow_alive_ttl_s` sets how long its heartbeat outlives it (default 45 s).
"""

from __future__ import annotations

import logging
import os
import socket
import uuid
from functools import cached_property
from time import time
from typing import Any

from kombu import Connection
from kombu.transport import redis as kombu_redis
from kombu.transport import virtual
from kombu.utils.encoding import bytes_to_str
from kombu.utils.json import dumps, loads

log = logging.getLogger(__name__)

WORKER_ID_OPTION = "markerflow_worker_id"
ALIVE_TTL_OPTION = "markerflow_alive_ttl_s"
#: delivery tag -> id of the worker holding it (next to kombu's `unacked` hash)
OWNER_SUFFIX = "_owner"
ALIVE_PREFIX = "markerflow.worker_alive."
#: The heartbeat is refreshed on each take and each restore sweep (every
#: `unacked_restore_interval` s, at most 10 s as services.worker.app sets it).
ALIVE_TTL_S = 45


def alive_key(worker_id: str) -> str:
    return f"{ALIVE_PREFIX}{worker_id}"


def default_worker_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


class RedisQoS(kombu_redis.QoS):
    """Redis QoS that records who holds each message, and leaves messages of a dead
    connection in Redis instead of crashing."""

    @cached_property
    def worker_id(self) -> str:
        transport = self.channel.connection
        return transport.worker_id

    @cached_property
    def alive_ttl_s(self) -> int:
        return int(
            self.channel.connection.client.transport_options.get(ALIVE_TTL_OPTION, ALIVE_TTL_S)
        )

    @cached_property
    def owner_key(self) -> str:
        return f"{self.unacked_key}{OWNER_SUFFIX}"

    def append(self, message: Any, delivery_tag: str) -> None:
        # kombu's, with the owner and the heartbeat in the same pipeline: a kill between
        # them would leave a message no one could tell was the dead worker's.
        delivery = message.delivery_info
        raw = dumps([message._raw, delivery["exchange"], delivery["routing_key"]])
        with self.pipe_or_acquire() as pipe:
            pipe.zadd(self.unacked_index_key, {delivery_tag: time()}).hset(
                self.unacked_key, delivery_tag, raw
            ).hset(self.owner_key, delivery_tag, self.worker_id).set(
                alive_key(self.worker_id), "1", ex=self.alive_ttl_s
            ).execute()
        virtual.QoS.append(self, message, delivery_tag)

    def _remove_from_indices(self, delivery_tag: str, pipe: Any = None) -> Any:
        # Used by ack, reject and every restore: the owner goes with the message.
        return super()._remove_from_indices(delivery_tag, pipe).hdel(self.owner_key, delivery_tag)

    def restore_visible(self, start: int = 0, num: int = 10, interval: int = 10) -> None:
        # Called every `unacked_restore_interval` s by a consuming worker's event loop.
        with self.channel.conn_or_acquire() as client:
            client.set(alive_key(self.worker_id), "1", ex=self.alive_ttl_s)
        super().restore_visible(start, num, interval)

    def _torn_down(self) -> bool:
        transport = self.channel.connection
        return transport is None or transport.client is None

    def restore_unacked(self, client: Any = None) -> None:
        if client is None and self._torn_down():
            log.warning(
                "broker connection lost with %d unacked message(s); Redis redelivers them after "
                "the visibility timeout",
                len(self._delivered),
            )
            self._delivered.clear()
            return
        super().restore_unacked(client)  # a clean shutdown: nothing is left held

    def ack(self, delivery_tag: str) -> None:
        # A task that outlived its connection: it is redelivered, and skips itself as done.
        if self._torn_down():
            log.warning("cannot ack %s on a lost connection; it will be redelivered", delivery_tag)
            virtual.QoS.ack(self, delivery_tag)
            return
        super().ack(delivery_tag)

    def reject(self, delivery_tag: str, requeue: bool = False) -> None:
        if self._torn_down():
            log.warning("cannot reject %s on a lost connection", delivery_tag)
            virtual.QoS.ack(self, delivery_tag)
            return
        super().reject(delivery_tag, requeue=requeue)


class RedisChannel(kombu_redis.Channel):
    QoS = RedisQoS


class RedisTransport(kombu_redis.Transport):
    Channel = RedisChannel

    def __init__(self, client: Any, **kwargs: Any) -> None:
        super().__init__(client, **kwargs)
        self.worker_id: str = client.transport_options.get(WORKER_ID_OPTION) or (
            default_worker_id()
        )


def _restore_one(channel: RedisChannel, client: Any, tag: bytes, worker_id: str) -> bool:
    qos: RedisQoS = channel.qos

    def restore(pipe: Any) -> bool:
        owner = pipe.hget(qos.owner_key, tag)
        if owner is None or bytes_to_str(owner) != worker_id:
            return False  # acked, or redelivered and taken by another worker since
        payload = pipe.hget(qos.unacked_key, tag)
        pipe.multi()
        qos._remove_from_indices(tag, pipe)
        if payload:
            message, exchange, routing_key = loads(bytes_to_str(payload))
            channel._do_restore_message(message, exchange, routing_key, pipe)
        return payload is not None

    return bool(
        client.transaction(restore, qos.owner_key, qos.unacked_key, value_from_callable=True)
    )


def restore_owned(url: str, transport_options: dict[str, Any], worker_id: str) -> int:
    """Make visible now every message the worker `worker_id` took and never acked; returns
    how many. Only for a worker known to be dead (its process has exited): a live one would
    see its tasks run twice. Messages of other workers on the same Redis are left alone."""
    options = {k: v for k, v in transport_options.items() if k != WORKER_ID_OPTION}
    # The supervisor waits on this before it restarts the worker: never for long.
    options.setdefault("socket_connect_timeout", 5)
    options.setdefault("socket_timeout", 10)
    with Connection(url, transport=RedisTransport, transport_options=options) as conn:
        channel: RedisChannel = conn.channel()
        try:
            client = channel.client
            owners = client.hgetall(channel.qos.owner_key)
            tags = [tag for tag, owner in owners.items() if bytes_to_str(owner) == worker_id]
            count = sum(_restore_one(channel, client, tag, worker_id) for tag in tags)
            client.delete(alive_key(worker_id))
        finally:
            channel.close()
    return count


def orphaned(client: Any, unacked_key: str = "unacked") -> dict[str, int]:
    """Per worker whose heartbeat has lapsed: how many messages it still holds. `client`: a
    redis.Redis on the broker."""
    owners: dict[str, list[bytes]] = {}
    for tag, owner in client.hgetall(f"{unacked_key}{OWNER_SUFFIX}").items():
        owners.setdefault(bytes_to_str(owner), []).append(tag)
    if not owners:
        return {}
    ids = list(owners)
    pipe = client.pipeline(transaction=False)
    for worker_id in ids:
        pipe.exists(alive_key(worker_id))
    for worker_id in ids:
        for tag in owners[worker_id]:
            pipe.hexists(unacked_key, tag)
    answers = pipe.execute()
    alive, held = answers[: len(ids)], iter(answers[len(ids) :])
    gone: dict[str, int] = {}
    for worker_id, up in zip(ids, alive, strict=True):
        count = sum(bool(next(held)) for _ in owners[worker_id])
        if not up and count:
            gone[worker_id] = count
    return gone
