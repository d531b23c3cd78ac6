"""What a worker process would otherwise pay on its first task, paid when it starts.

Measured on a 2-core machine, the first task of each pool process took about 0.2 s more than
the next ones: SQLAlchemy configured every ORM mapper on the first query (in each child, as the
parent never queried), the child created its database engine and its connections to the
result backend and the broker, and the per-camera step imported its module. Here the parent
configures the mappers, imports the step modules and rehearses a static and a dynamic run's
bookkeeping on a scratch database (services.worker.rehearsal: SQLAlchemy's first use of each
statement) once before it forks its pool, and freezes what it then holds out of the garbage
collector's reach (the children inherit all that); each child opens its connections as it
starts.
"""

from __future__ import annotations

import gc
import importlib
import logging

from celery import Celery
from celery.exceptions import BackendError
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import configure_mappers

from services.db.engine import get_engine
from services.settings import get_settings
from services.worker.celery_dispatcher import PUBLISH_ERRORS

log = logging.getLogger(__name__)

#: Modules the steps import on their first call (pipeline.run.steps keeps them lazy for the API).
STEP_MODULES = ("pipeline.run.process", "pipeline.run.pose_step")
#: A task id nobody uses: reading its state opens the result backend's connection.
PROBE_TASK_ID = "markerflow-warm-up"


def prepare_parent() -> None:
    """In the worker's main process, before the pool forks: work the children share."""
    configure_mappers()
    for name in STEP_MODULES:
        importlib.import_module(name)
    from services.worker import rehearsal  # imports the tasks module, which imports this one

    log.info("warm-up: a task's bookkeeping rehearsed in %.2f s", rehearsal.rehearse())
    # Last: every child starts with all the parent holds now. Frozen, it is left out of the
    # children's garbage collections, whose passes over it otherwise cost time and touched
    # (so copied) every page of it, and the first run of a fresh pool process paid for that.
    gc.collect()
    gc.freeze()


def warm_child(app: Celery) -> None:
    """In a pool process, once forked: its database, result backend and broker connections.
    A service that is down is only logged; the first task retries against it as usual."""
    try:
        with get_engine(get_settings().database_url).connect():
            pass
    except SQLAlchemyError as exc:
        log.warning("warm-up: the database is not reachable yet: %s", exc)
    try:
        app.backend.get_task_meta(PROBE_TASK_ID)
        with app.producer_or_acquire() as producer:
            producer.connection.ensure_connection(max_retries=0)
    except (*PUBLISH_ERRORS, BackendError) as exc:
        log.warning("warm-up: the broker or result backend is not reachable yet: %s", exc)
