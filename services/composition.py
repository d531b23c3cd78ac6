"""Where the API and the workers are put together; neither package imports the other.

`create_production_app` is the API as deployed (`uvicorn --factory
services.composition:create_production_app`): runs go to Celery (Redis broker from
MARKERFLOW_REDIS_URL); the schema is migrated by the separate `alembic upgrade head` step
(docker-compose's `migrate` service), never here. `serve` is `markerflow serve`: the API and one
embedded worker (services.worker.embedded) on this machine.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI

from services.api.app import create_app
from services.settings import SECRET_FILE, Settings, get_settings

log = logging.getLogger(__name__)


def create_production_app() -> FastAPI:
    from services.worker.celery_dispatcher import CeleryDispatcher

    settings = get_settings()
    return create_app(settings, dispatcher=CeleryDispatcher(settings=settings), warm=True)


def proxy_options(forwarded_allow_ips: str) -> dict[str, Any]:
    """uvicorn's options for `X-Forwarded-For`: believed only from the proxies named
    (comma-separated addresses or networks, `*` for any); none named, never. uvicorn's own
    default believes it from 127.0.0.1, so any local process could pick its client address
    (and step around the failed-authentication limit)."""
    trusted = forwarded_allow_ips.strip()
    if not trusted:
        return {"proxy_headers": False}
    return {"proxy_headers": True, "forwarded_allow_ips": trusted}


def serve(
    host: str, port: int, settings: Settings | None = None, *, forwarded_allow_ips: str = ""
) -> None:
    """Migrate the database, start the worker, then serve the API until interrupted.
    `forwarded_allow_ips`: see proxy_options."""
    import uvicorn

    from services.db.migrate import upgrade_head
    from services.storage import LocalArtifactStore
    from services.worker.celery_dispatcher import CeleryDispatcher
    from services.worker.health import QueueProbe
    from services.worker.supervisor import WorkerSupervisor

    settings = settings or get_settings()
    settings.ensure_dirs()
    if settings.secret_key is None:  # made now, on first start, not at the first video link
        settings.signing_key()
        log.info("video links are signed with the key kept in %s", settings.data_dir / SECRET_FILE)
    upgrade_head(settings.database_url)
    partials = LocalArtifactStore.from_settings(settings).remove_partials()
    if partials:
        log.warning(
            "removed %d partial file(s) of writes cut short when serve last stopped", partials
        )
    supervisor = WorkerSupervisor(settings).start()
    try:
        app = create_app(
            settings,
            dispatcher=CeleryDispatcher(settings=settings),
            health_probe=QueueProbe(settings, supervisor=supervisor),
            warm=True,
        )
        uvicorn.run(app, host=host, port=port, **proxy_options(forwarded_allow_ips))
    finally:
        supervisor.stop()
