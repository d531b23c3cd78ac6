"""The Celery app, configured from `services.settings` (broker and result backend) and
`WorkerSettings` (the knobs only the queue has).

`celery -A services.worker.app worker -Q pose,cpu` finds the module-level `app`, whose
configuration is read lazily, the first time Celery needs it. Code that sends tasks (the API's
dispatcher) builds its own app with `create_celery(settings, send_only=True)` and never imports
the tasks, so the API process loads neither OpenSim nor onnxruntime.

Environment (besides the `MARKERFLOW_*` of services.settings):
- `MARKERFLOW_WORKER_VISIBILITY_TIMEOUT_S`: seconds before a task taken by a worker that died
  is delivered again (Redis and the embedded SQLite broker). Default: the longest hard time
  limit plus 10 minutes. Keep it above every task's hard limit, or a slow task runs twice.
- `MARKERFLOW_WORKER_STATIC_WAIT_S` / `MARKERFLOW_WORKER_STATIC_WAIT_TRIES`: a dynamic trial's
  IK whose static trial is still being processed checks again this often, this many times.
- `MARKERFLOW_WORKER_INSTANCE_ID`: names this worker in Redis, where it records the tasks it
  holds, so that whoever sees it die can redeliver them at once (services.worker.redis_transport;
  `markerflow serve`'s supervisor sets it). Default: a new id per process.
- `MARKERFLOW_WORKER_SQLITE_POLLING_INTERVAL_S`: how often an idle worker polls the SQLite
  broker when nothing wakes it (default 2, also the most Celery waits; senders and the
  worker's own acks wake it, see services.worker.wakeup).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from celery import Celery
from pydantic import PositiveFloat, PositiveInt
from pydantic_settings import BaseSettings, SettingsConfigDict

from services.settings import Settings, get_settings
from services.worker.queues import Queue, default_visibility_timeout_s, kombu_queues, task_routes
from services.worker.redis_transport import WORKER_ID_OPTION

SQLA_PREFIX = "sqla+"
SAFE_SQLA_TRANSPORT = "services.worker.transport:Transport"
SAFE_REDIS_TRANSPORT = "services.worker.redis_transport:RedisTransport"
SEND_ONLY_REDIS_BACKEND = "services.worker.results:SendOnlyRedisBackend"
SQLITE_WAL = "services.worker.transport:sqlite_wal"
SQLITE_BUSY_TIMEOUT_S = 30
RESULT_EXPIRES_S = 7 * 24 * 3600
#: Set to 1 in every worker process: concurrency comes from processes, not threads.
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


class WorkerSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="MARKERFLOW_WORKER_", extra="ignore", frozen=True)

    visibility_timeout_s: PositiveInt | None = None
    static_wait_s: PositiveInt = 15
    static_wait_tries: PositiveInt = 480
    #: How often an idle worker asks the SQLite broker for work when nothing woke it
    #: (services.worker.wakeup: a sender's put, or the worker's own ack; Redis pushes
    #: instead). Celery's worker loop asks at least every 2 s, whatever this says. Polling
    #: alone at 0.5 s cost about 1 s of queue overhead per trial (5 steps, each picked up late).
    sqlite_polling_interval_s: PositiveFloat = 2.0
    instance_id: str | None = None

    @property
    def visibility_timeout(self) -> int:
        return self.visibility_timeout_s or default_visibility_timeout_s()


@lru_cache(maxsize=1)
def get_worker_settings() -> WorkerSettings:
    return WorkerSettings()


def broker_settings(settings: Settings) -> tuple[str, str | None]:
    """(broker URL, transport) for Celery: kombu's transports with the fixes of
    services.worker.transport (the SQLite broker redelivers what a dead worker had taken) and
    services.worker.redis_transport (who holds what, and a lost connection survived)."""
    url = settings.broker_url
    if url.startswith(SQLA_PREFIX):
        return url[len(SQLA_PREFIX) :], SAFE_SQLA_TRANSPORT
    if url.startswith(("redis://", "rediss://")):
        return url, SAFE_REDIS_TRANSPORT
    return url, None


def restore_mutex_expire_s(visibility_timeout_s: int) -> int:
    """How long the lock of a sweep for lapsed messages lives. A sweep takes milliseconds,
    but a lock taken the instant Redis went down is never released, and with kombu's 5
    minutes it stopped every redelivery that long after the restart."""
    return max(5, min(60, visibility_timeout_s // 4))


def celery_config(settings: Settings, worker: WorkerSettings) -> dict[str, Any]:
    broker_url, transport = broker_settings(settings)
    visibility = worker.visibility_timeout
    transport_options: dict[str, Any] = {"visibility_timeout": visibility}
    if transport == SAFE_REDIS_TRANSPORT:
        # Sweep for messages of dead workers every few seconds (kombu's default: ~100 s).
        transport_options["unacked_restore_interval"] = max(1, min(10, visibility // 4))
        transport_options["unacked_restore_throttle"] = 1
        transport_options["unacked_mutex_expire"] = restore_mutex_expire_s(visibility)
        if worker.instance_id:
            transport_options[WORKER_ID_OPTION] = worker.instance_id
    if broker_url.startswith("sqlite"):
        transport_options["connect_args"] = {"timeout": SQLITE_BUSY_TIMEOUT_S}
        transport_options["polling_interval"] = worker.sqlite_polling_interval_s
    config: dict[str, Any] = {
        "broker_url": broker_url,
        "broker_transport_options": transport_options,
        "broker_connection_retry_on_startup": True,
        "broker_connection_max_retries": None,
        "broker_channel_error_retry": True,
        "result_backend": settings.result_backend,
        "result_expires": RESULT_EXPIRES_S,
        "result_backend_always_retry": True,
        "result_backend_max_retries": 10,
        "result_backend_transport_options": {"visibility_timeout": visibility},
        "database_engine_options": {"connect_args": {"timeout": SQLITE_BUSY_TIMEOUT_S}}
        if settings.result_backend.startswith("db+sqlite")
        else {},
        "database_engine_callback": SQLITE_WAL,
        # Long tasks: ack after the work, one message per process at a time.
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "task_acks_on_failure_or_timeout": True,
        "worker_prefetch_multiplier": 1,
        "worker_cancel_long_running_tasks_on_connection_loss": False,
        # No STARTED state: a write to the result backend per task that nothing reads (the
        # run's steps record what is running).
        "task_track_started": False,
        "task_serializer": "json",
        "result_serializer": "json",
        "accept_content": ["json"],
        "task_queues": kombu_queues(),
        "task_default_queue": Queue.CPU.value,
        "task_default_routing_key": Queue.CPU.value,
        "task_create_missing_queues": False,
        "task_routes": task_routes(),
        "task_publish_retry": True,
        "task_publish_retry_policy": {
            "max_retries": 3,
            "interval_start": 0.2,
            "interval_step": 0.5,
            "interval_max": 2.0,
        },
        # OpenSim and onnxruntime hold native memory; a fresh process now and then keeps it flat.
        "worker_max_tasks_per_child": 100,
        "enable_utc": True,
    }
    if transport is not None:
        config["broker_transport"] = transport
    return config


def create_celery(
    settings: Settings | None = None,
    worker: WorkerSettings | None = None,
    *,
    send_only: bool = False,
) -> Celery:
    """An app configured now from `settings` (default: get_settings()). `send_only`: for a
    process that sends tasks and never waits for them (see services.worker.results)."""
    config = celery_config(settings or get_settings(), worker or get_worker_settings())
    if send_only and config["result_backend"].startswith(("redis://", "rediss://")):
        config["result_backend"] = f"{SEND_ONLY_REDIS_BACKEND}+{config['result_backend']}"
    celery = Celery("markerflow", set_as_current=False)
    celery.conf.update(config)
    return celery


def _lazy_config() -> dict[str, Any]:
    return celery_config(get_settings(), get_worker_settings())


# For the celery command line; configured on first use, not at import.
app = Celery("markerflow", include=["services.worker.tasks"])
app.add_defaults(_lazy_config)
