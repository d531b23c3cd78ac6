"""kombu's SQLAlchemy transport (the embedded, server-less broker), made crash-safe.

The stock transport marks a message invisible when a worker takes it and never looks at it
again: a worker killed mid-task (kill -9, power loss) loses the message, and acked ones pile up
forever. Here, as with Redis, a taken message stays invisible until the worker acks it (then its
row is deleted) or until `visibility_timeout` seconds pass, when it becomes visible again and is
redelivered. A rejected-with-requeue or shutdown-restored message is made visible in place, not
copied, so it is never delivered twice from two rows.

Select it with broker_transport = "services.worker.transport:Transport" and a plain SQLAlchemy
URL (`sqlite:///broker.db`); the transport options take `visibility_timeout` (seconds).
On SQLite, a worker waiting for work is woken by whoever puts a message
(services.worker.wakeup) instead of only polling: `polling_interval` is then a fallback.

Redis has its own: services.worker.redis_transport.
"""

from __future__ import annotations

import json
import logging
import os
import time
from datetime import datetime, timedelta
from queue import Empty
from typing import Any

from kombu.transport import sqlalchemy as sqla
from kombu.transport import virtual
from kombu.utils.encoding import bytes_to_str
from sqlalchemy import Engine, MetaData, Table, create_engine, delete, event, text, update

from services.worker.wakeup import Waiter, notify, wake_dir

log = logging.getLogger(__name__)

DEFAULT_VISIBILITY_TIMEOUT_S = 3600
#: Marks the log line of a message found by polling (tests look for it).
POLLED = "broker poll"
# kombu's own options, which the stock transport strips before create_engine(**options).
_NOT_ENGINE_OPTIONS = (
    "queue_tablename",
    "message_tablename",
    "callback",
    "errback",
    "max_retries",
    "interval_start",
    "interval_step",
    "interval_max",
    "retry_errors",
    "visibility_timeout",
    "polling_interval",
)


def sqlite_wal(engine: Engine) -> None:
    """Open a SQLite engine's connections in WAL mode (the broker's, and the embedded result
    backend's through Celery's `database_engine_callback`). Its default journal syncs the
    database and its journal on every commit, and each put, take and ack commits; the WAL
    syncs one log instead, and readers no longer block the writer. Just as durable
    (synchronous stays FULL)."""
    if engine.dialect.name != "sqlite":
        return

    @event.listens_for(engine, "connect")
    def _wal(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute("PRAGMA journal_mode=WAL")
        finally:
            cursor.close()


class QoS(virtual.QoS):
    # Each frees a prefetch slot: the consumer, maybe waiting on its socket because it was
    # full when the next task's wake-up came, looks again now (see services.worker.wakeup).
    def ack(self, delivery_tag: str) -> None:
        self.channel.delete_delivered(delivery_tag)
        super().ack(delivery_tag)
        self.channel.connection.poke_consumer()

    def reject(self, delivery_tag: str, requeue: bool = False) -> None:
        if not requeue:
            self.channel.delete_delivered(delivery_tag)
        super().reject(delivery_tag, requeue=requeue)  # requeue -> Channel._restore
        self.channel.connection.poke_consumer()


class Channel(sqla.Channel):
    QoS = QoS

    def __init__(self, connection: Any, **kwargs: Any) -> None:
        super().__init__(connection, **kwargs)
        options = connection.client.transport_options
        self.visibility_timeout = float(
            options.get("visibility_timeout", DEFAULT_VISIBILITY_TIMEOUT_S)
        )
        self._next_restore = 0.0

    # The delivery tag -> row id map lives on the transport: kombu may ack or reject a
    # message on another channel of the same connection than the one that took it.
    @property
    def _rows(self) -> dict[str, int]:
        return self.connection.delivered_rows

    def _engine_from_config(self) -> Any:
        conninfo = self.connection.client
        options = {
            k: v for k, v in conninfo.transport_options.items() if k not in _NOT_ENGINE_OPTIONS
        }
        engine = create_engine(conninfo.hostname, **options)
        sqlite_wal(engine)
        return engine

    @property
    def _table(self) -> Any:
        return self.message_cls.__table__

    def _put(self, queue: str, payload: Any, **kwargs: Any) -> None:
        super()._put(queue, payload, **kwargs)  # committed: a woken worker will see it
        notify(self.connection.wake_dir)

    def _get(self, queue: str) -> dict[str, Any]:
        obj = self._get_or_create(queue)
        if self.session.bind.name == "sqlite":
            self.session.execute(text("BEGIN IMMEDIATE TRANSACTION"))
        try:
            self._restore_expired()
            msg = (
                self.session.query(self.message_cls)
                .with_for_update()
                .filter(self.message_cls.queue_id == obj.id)
                .filter(self.message_cls.visible != False)  # noqa: E712 (SQL expression)
                .order_by(self.message_cls.sent_at)
                .order_by(self.message_cls.id)
                .limit(1)
                .first()
            )
            if msg is None:
                raise Empty()
            # `sent_at` is updated to now on every update: it records when it was taken.
            msg.visible = False
            payload = json.loads(bytes_to_str(msg.payload))
            self._rows[payload["properties"]["delivery_tag"]] = msg.id
            return payload
        finally:
            self.session.commit()

    def _restore_expired(self) -> None:
        """Make visible again every message taken more than visibility_timeout ago and not
        acked since (its worker died). Checked at most every quarter of the timeout."""
        now = time.monotonic()
        if now < self._next_restore:
            return
        self._next_restore = now + min(self.visibility_timeout / 4, 30.0)
        cutoff = datetime.now() - timedelta(seconds=self.visibility_timeout)
        table = self._table
        result = self.session.execute(
            update(table)
            .where(table.c.visible == False, table.c.timestamp < cutoff)  # noqa: E712
            .values(visible=True)
        )
        if result.rowcount:
            log.warning(
                "redelivering %d message(s) not acked within %ss (a worker was lost)",
                result.rowcount,
                self.visibility_timeout,
            )

    def _restore(self, message: Any) -> None:
        # Rejected with requeue, or unacked at shutdown: show the same row again.
        row = self._rows.pop(message.delivery_tag, None)
        if row is None:
            super()._restore(message)
            return
        engine, _ = self._open()
        with engine.begin() as conn:
            conn.execute(update(self._table).where(self._table.c.id == row).values(visible=True))

    def _restore_at_beginning(self, message: Any) -> None:
        self._restore(message)

    def delete_delivered(self, delivery_tag: str) -> None:
        """Drop an acked message's row. Runs on whichever thread acks, so it uses its own
        connection from the (thread-safe) engine, not the channel's session."""
        row = self._rows.pop(delivery_tag, None)
        if row is None:
            return
        engine, _ = self._open()
        with engine.begin() as conn:
            conn.execute(delete(self._table).where(self._table.c.id == row))


class Transport(sqla.Transport):
    Channel = Channel

    def __init__(self, client: Any, **kwargs: Any) -> None:
        super().__init__(client, **kwargs)
        self.delivered_rows: dict[str, int] = {}
        self.wake_dir = wake_dir(client.hostname) if client.hostname else None
        self._waiter: Waiter | None = None
        self._waiter_pid = 0
        #: the consumer's last wait ended on its timeout, not on a wake-up
        self._timed_out = False

    def drain_events(self, connection: Any, timeout: float | None = None) -> None:
        """kombu's loop, except that an empty poll waits for a wake-up (or the polling
        interval, as a fallback) instead of sleeping the whole interval. (Celery's worker
        calls it with a 2 s timeout, so it polls at least that often whatever the interval.)

        A message taken after a wait that timed out, with no wake-up pending for it, was
        found by polling: logged, since each one means a step waited for the poll."""
        if self.wake_dir is None:
            super().drain_events(connection, timeout)
            return
        if self._waiter is None or self._waiter_pid != os.getpid():  # none yet, or forked
            self._waiter, self._waiter_pid = Waiter(self.wake_dir), os.getpid()
        start = time.monotonic()
        while True:
            try:
                self.cycle.get(self._deliver, timeout=timeout)
            except Empty:
                left = None if timeout is None else timeout - (time.monotonic() - start)
                if left is not None and left <= 0:
                    raise TimeoutError() from None
                wait = self.polling_interval or 1.0
                self._timed_out = not self._waiter.wait(wait if left is None else min(wait, left))
                continue
            # The wake-up of a put (or an ack) races the poll that found it: it is pending now.
            if self._timed_out and not self._waiter.wait(0.0):
                log.info("%s: took a message no wake-up announced (found by polling)", POLLED)
            self._timed_out = False
            return

    def poke_consumer(self) -> None:
        """Wake this process's waiting consumer, from any thread."""
        waiter = self._waiter
        if waiter is not None and self._waiter_pid == os.getpid():
            waiter.poke()

    def close_connection(self, connection: Any) -> None:
        if self._waiter is not None and self._waiter_pid == os.getpid():
            self._waiter.close()
            self._waiter = None
        super().close_connection(connection)


def restore_all(url: str, message_tablename: str = "kombu_message") -> int:
    """Make every taken-but-unacked message visible now; returns how many.

    Only safe when no worker is running on this broker, e.g. when the embedded install starts
    its single worker: whatever was taken then belonged to a worker that is gone.
    """
    engine = create_engine(url)
    try:
        with engine.begin() as conn:
            if not engine.dialect.has_table(conn, message_tablename):
                return 0
            table = Table(message_tablename, MetaData(), autoload_with=conn)
            result = conn.execute(
                update(table).where(table.c.visible == False).values(visible=True)  # noqa: E712
            )
            return result.rowcount
    finally:
        engine.dispose()
