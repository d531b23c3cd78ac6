"""What the API expects of the task queue, and what the worker package provides.

A `Dispatcher` takes a committed run (the API commits the Run first and enqueues second, so a
worker always finds the row it is given); a `HealthProbe` reports the worker, the broker and the
queue for `GET /health`. The API reads both from `app.state` (set by `create_app`), so it imports
no Celery; services.worker implements them, services.composition plugs them in.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable

from pydantic import BaseModel, Field


class DispatchError(Exception):
    """The queue could not take the run (broker down, not configured). Answered with 503;
    the run is marked failed so it can be retried."""


@runtime_checkable
class Dispatcher(Protocol):
    def enqueue_run(self, run_id: int) -> str:
        """Queue the run for a worker; return the queue's task id. Raise DispatchError when
        the queue cannot take it. The worker resumes from the run's first step not done."""
        ...


@runtime_checkable
class Warmable(Protocol):
    """A dispatcher (or probe) with work to do before its first call: imports, connections."""

    def warm(self) -> None:
        """Do it now (the API calls this at startup, so no user's request pays for it). Must
        not raise for a queue that is down: its first real call reports that."""
        ...


class UnconfiguredDispatcher:
    """The default until a real queue is plugged in: refuses every run, saying why."""

    def enqueue_run(self, run_id: int) -> str:
        raise DispatchError(
            "no task queue is configured for this API; start it with a dispatcher, "
            "e.g. create_app(dispatcher=...)"
        )


class RecordingDispatcher:
    """Records the run ids it is given (tests, demos); `fail` makes it refuse them."""

    def __init__(self, *, fail: bool = False) -> None:
        self.run_ids: list[int] = []
        self.fail = fail
        self._lock = threading.Lock()

    def enqueue_run(self, run_id: int) -> str:
        if self.fail:
            raise DispatchError("recording dispatcher set to fail")
        with self._lock:
            self.run_ids.append(run_id)
            return f"recorded-{run_id}-{len(self.run_ids)}"


class ComponentHealth(BaseModel):
    alive: bool | None = Field(description="null: not watched from this API process")
    detail: str


class QueueHealth(BaseModel):
    depth: int | None = Field(description="tasks waiting to be taken (null: unknown)")
    oldest_task_age_s: float | None = Field(
        description="seconds the oldest waiting task has waited (null: none, or unknown)"
    )


class HealthProbe(Protocol):
    def worker(self) -> ComponentHealth: ...

    def broker(self) -> ComponentHealth: ...

    def queue(self) -> QueueHealth: ...


class NoProbe:
    """No queue plugged in (tests, an API with no workers): nothing to watch."""

    def worker(self) -> ComponentHealth:
        return ComponentHealth(alive=None, detail="not watched from this process")

    def broker(self) -> ComponentHealth:
        return ComponentHealth(alive=None, detail="not watched from this process")

    def queue(self) -> QueueHealth:
        return QueueHealth(depth=None, oldest_task_age_s=None)
