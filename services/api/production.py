"""The API as deployed: `uvicorn --factory services.api.production:create_production_app`.

Runs go to Celery (Redis broker from MARKERFLOW_REDIS_URL); the schema is migrated by the
separate `alembic upgrade head` step (docker-compose's `migrate` service), never here.
"""

from __future__ import annotations

from fastapi import FastAPI

from services.api.app import create_app
from services.settings import get_settings


def create_production_app() -> FastAPI:
    from services.worker.dispatch import CeleryDispatcher

    settings = get_settings()
    return create_app(settings, dispatcher=CeleryDispatcher(settings=settings))
