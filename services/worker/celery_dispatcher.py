"""`CeleryDispatcher`: the API's `Dispatcher`, sending each run's canvas to the broker.

It reads the runs (committed by the API before it is called) to shape their canvases, and
returns each run's finalize task id: that task succeeds when the run is done.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from celery import Celery
from kombu.exceptions import OperationalError as KombuOperationalError
from kombu.utils.url import maybe_sanitize_url
from sqlalchemy.exc import SQLAlchemyError

from services.db.engine import session_scope
from services.db.errors import NotFoundError
from services.queue_contract import DispatchError
from services.settings import Settings, get_settings
from services.worker.app import create_celery
from services.worker.orchestration import canvases, plan_run

log = logging.getLogger(__name__)


class PartialDispatchError(DispatchError):
    """Some runs were sent before the broker refused the rest."""

    def __init__(self, message: str, enqueued: dict[int, str], refused: list[int]) -> None:
        super().__init__(message)
        self.enqueued = enqueued
        self.refused = refused


def _publish_errors() -> tuple[type[BaseException], ...]:
    errors: list[type[BaseException]] = [KombuOperationalError, SQLAlchemyError, OSError]
    try:
        from redis.exceptions import RedisError
    except ImportError:
        return tuple(errors)
    return (*errors, RedisError)


PUBLISH_ERRORS = _publish_errors()


class CeleryDispatcher:
    """Implements services.queue_contract.Dispatcher over the Celery app of `settings`."""

    def __init__(self, app: Celery | None = None, *, settings: Settings | None = None) -> None:
        self.settings = settings or get_settings()
        self.app = app or create_celery(self.settings, send_only=True)

    def warm(self) -> None:
        """Load the result backend and the event dispatcher (Celery imports both on the first
        send) and connect to the broker, so the first run's POST does not wait for them."""
        self.app.backend  # noqa: B018 (a lazy property: reading it loads the backend)
        self.app.events.Dispatcher  # noqa: B018 (the same, for the task-sent events)
        try:
            with self.app.producer_or_acquire() as producer:
                producer.connection.ensure_connection(max_retries=0)  # one try; no wait
        except PUBLISH_ERRORS as exc:
            broker = maybe_sanitize_url(self.app.conf.broker_url)
            log.warning("the task queue at %s is not reachable yet: %s", broker, exc)

    def enqueue_run(self, run_id: int) -> str:
        return self.enqueue_runs([run_id])[run_id]

    def enqueue_runs(self, run_ids: Sequence[int]) -> dict[int, str]:
        """Send the runs' canvases; {run_id: task id}. A session's static run sent together
        with its dynamic runs goes first, and they follow it (see orchestration)."""
        try:
            with session_scope(self.settings.database_url) as db:
                plans = [plan_run(db, run_id) for run_id in dict.fromkeys(run_ids)]
        except NotFoundError as exc:
            raise DispatchError(f"cannot queue: {exc}") from exc
        except SQLAlchemyError as exc:
            raise DispatchError(f"cannot read the runs to queue: {exc}") from exc
        enqueued: dict[int, str] = {}
        planned = canvases(self.app, plans)
        for i, canvas in enumerate(planned):
            try:
                canvas.signature.apply_async()
            except PUBLISH_ERRORS as exc:
                broker = maybe_sanitize_url(self.app.conf.broker_url)
                refused = [r for c in planned[i:] for r in c.task_ids]
                message = f"the task queue at {broker} did not take run(s) {refused}: {exc}"
                log.error(message)
                if enqueued:
                    raise PartialDispatchError(message, enqueued, refused) from exc
                raise DispatchError(message) from exc
            enqueued.update(canvas.task_ids)
        return enqueued
