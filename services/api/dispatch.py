"""How the API hands a queued run to the workers.

The app reads its `Dispatcher` from `app.state.dispatcher` (set by `create_app`), so the
worker package can plug in its Celery dispatcher without the API importing Celery. The API
commits the Run first and enqueues second, so a worker always finds the row it is given.
"""

from __future__ import annotations

import threading
from typing import Protocol, runtime_checkable


class DispatchError(Exception):
    """The queue could not take the run (broker down, not configured). Answered with 503;
    the run is marked failed so it can be retried."""


@runtime_checkable
class Dispatcher(Protocol):
    def enqueue_run(self, run_id: int) -> str:
        """Queue the run for a worker; return the queue's task id. Raise DispatchError when
        the queue cannot take it. The worker resumes from the run's first step not done."""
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
