"""The queue's side of `GET /health` (a services.queue_contract.HealthProbe): the worker's
and the broker's liveness and the oldest waiting task's age.

- Worker: from the supervisor when `markerflow serve` runs it; otherwise not watched. With
  Redis, also down while any worker that stopped beating still holds tasks (their runs wait
  for a redelivery; services.worker.redis_transport).
- Broker: the embedded SQLite broker is read directly (a waiting task is a visible row;
  its age is that of its `timestamp`); Redis is pinged, and the depth is the queues' length
  (Redis keeps no enqueue time, so the age is unknown there).
"""

from __future__ import annotations

import logging
from datetime import datetime

from sqlalchemy import create_engine, text
from sqlalchemy.exc import SQLAlchemyError

from services.queue_contract import ComponentHealth, QueueHealth
from services.settings import Settings
from services.worker.app import broker_settings
from services.worker.queues import Queue
from services.worker.redis_transport import orphaned
from services.worker.supervisor import WorkerSupervisor

log = logging.getLogger(__name__)

TIMEOUT_S = 2.0


class QueueProbe:
    def __init__(self, settings: Settings, *, supervisor: WorkerSupervisor | None = None) -> None:
        self.settings = settings
        self.supervisor = supervisor
        url, _ = broker_settings(settings)
        self._sqlite = url.startswith("sqlite")
        self._engine = (
            create_engine(url, connect_args={"timeout": TIMEOUT_S}) if self._sqlite else None
        )
        self._redis = None
        if not self._sqlite:
            import redis

            self._redis = redis.Redis.from_url(
                url, socket_timeout=TIMEOUT_S, socket_connect_timeout=TIMEOUT_S
            )

    def worker(self) -> ComponentHealth:
        lost = self._lost_tasks()
        if self.supervisor is None:
            if lost:
                return ComponentHealth(alive=False, detail=lost)
            return ComponentHealth(alive=None, detail="not watched from this process")
        state = self.supervisor.state()
        detail = f"pid {state.pid}, {state.restarts} restart(s)"
        if state.last_exit:
            detail += f"; last {state.last_exit}"
        if lost:
            detail += f"; {lost}"
        return ComponentHealth(alive=state.alive and not lost, detail=detail)

    def _lost_tasks(self) -> str | None:
        """What workers that are gone still hold on Redis, in words; None if nothing."""
        if self._redis is None:
            return None
        try:
            gone = orphaned(self._redis)
        except Exception as exc:  # noqa: BLE001 (redis's errors; broker() reports them)
            log.warning("could not read the tasks held on Redis: %s", exc)
            return None
        if not gone:
            return None
        return (
            f"{sum(gone.values())} task(s) held by {len(gone)} worker(s) that stopped "
            "answering; they run again when the worker's supervisor restarts it, or after "
            "the visibility timeout"
        )

    def broker(self) -> ComponentHealth:
        try:
            if self._engine is not None:
                with self._engine.connect() as conn:
                    conn.execute(text("SELECT 1"))
                return ComponentHealth(alive=True, detail="embedded SQLite broker")
            assert self._redis is not None
            self._redis.ping()
            return ComponentHealth(alive=True, detail="Redis")
        except (SQLAlchemyError, OSError, ConnectionError) as exc:
            log.warning("broker health check failed: %s", exc)
            return ComponentHealth(alive=False, detail=f"unreachable ({type(exc).__name__})")
        except Exception as exc:  # noqa: BLE001 (redis's errors; /health must answer)
            log.warning("broker health check failed: %s", exc)
            return ComponentHealth(alive=False, detail=f"unreachable ({type(exc).__name__})")

    def queue(self) -> QueueHealth:
        try:
            if self._engine is not None:
                return self._sqlite_queue()
            assert self._redis is not None
            depth = sum(int(self._redis.llen(q.value)) for q in Queue)
            return QueueHealth(depth=depth, oldest_task_age_s=None)
        except Exception as exc:  # noqa: BLE001 (as above)
            log.warning("queue health check failed: %s", exc)
            return QueueHealth(depth=None, oldest_task_age_s=None)

    def _sqlite_queue(self) -> QueueHealth:
        assert self._engine is not None
        with self._engine.connect() as conn:
            if not self._engine.dialect.has_table(conn, "kombu_message"):
                return QueueHealth(depth=0, oldest_task_age_s=None)
            depth, oldest = conn.execute(
                text("SELECT count(*), min(timestamp) FROM kombu_message WHERE visible = 1")
            ).one()
        age = None
        if oldest is not None:
            # kombu writes local naive datetimes (datetime.now()).
            when = oldest if isinstance(oldest, datetime) else datetime.fromisoformat(oldest)
            age = max(0.0, (datetime.now() - when).total_seconds())
        return QueueHealth(depth=int(depth), oldest_task_age_s=age)
