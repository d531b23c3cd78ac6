"""The FastAPI application. `create_app()` touches neither the database nor the disk:
migrations run as a separate pre-start step (`services.db.migrate.upgrade_head`), and the
lifespan only creates the data directories (and, with `warm`, builds the routes and connects
the queue: `warm_up`).

Run it with e.g. `uvicorn --factory services.api.app:create_app`.
"""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import APIRouter, FastAPI, Request
from fastapi.routing import APIRoute
from starlette.routing import compile_path
from starlette.types import ASGIApp

from services.api.auth_limit import FailedAuthLimiter
from services.api.db_gate import DbGate, set_thread_limit
from services.api.docs_pages import install_docs
from services.api.errors import install_error_handlers
from services.api.health import Health, health_report
from services.api.input_policy import InputPolicy
from services.api.openapi_doc import ERROR_RESPONSES, install_openapi
from services.api.polled_reads import install_polled_reads
from services.api.processing import pipeline_version
from services.api.routes import (
    artifacts,
    auth,
    batches,
    geometry,
    media,
    runs,
    sessions,
    subjects,
    trials,
    uploads,
    users,
)
from services.api.security_headers import SecurityHeaders
from services.api.token_cache import TokenCache
from services.dashboard.mount import STATIC_DIR, mount_dashboard
from services.queue_contract import (
    Dispatcher,
    HealthProbe,
    NoProbe,
    UnconfiguredDispatcher,
    Warmable,
)
from services.settings import Settings, get_settings
from services.storage import ArtifactStore, LocalArtifactStore

API_PREFIX = "/api/v1"


def health(request: Request) -> Health:
    """The API's version and, when a queue is plugged in, the worker's and the broker's
    liveness and the oldest waiting task's age. 200 even when `status` is "degraded"."""
    return health_report(request, pipeline_version())


class MarkerflowApp(FastAPI):
    """FastAPI with the security headers outside Starlette's ServerErrorMiddleware (which
    sits outside every `add_middleware` one), so an unhandled exception's 500 carries them
    and `Cache-Control: no-store` like any other response."""

    def build_middleware_stack(self) -> ASGIApp:
        return SecurityHeaders(super().build_middleware_stack(), api_prefix=API_PREFIX)


def api_router() -> APIRouter:
    router = APIRouter(prefix=API_PREFIX, responses=ERROR_RESPONSES)
    router.add_api_route("/health", health, methods=["GET"], tags=["health"])
    # Matched in this order, route by route, on every request: the routes dashboards poll
    # come first (matching /runs/{id} behind the others cost more than its handler).
    modules = (runs, sessions, trials, batches, artifacts, media, uploads, subjects, users, auth)
    for module in modules:
        router.include_router(module.router)
    return router


def warm_up(app: FastAPI) -> None:
    """What the first requests would otherwise pay (about 1 s on a small machine): FastAPI
    builds each route's handler (dependencies, response models) on the route's first
    request, and the dispatcher loads Celery's backend and connects on its first send."""
    app.openapi()  # walks every route, building and caching each handler on the way
    for part in (app.state.dispatcher, app.state.health_probe):
        if isinstance(part, Warmable):
            part.warm()


def _upload_routes() -> list[tuple[str, re.Pattern[str]]]:
    """The routes that stream their own (multipart) body under the upload size limit."""
    return [
        (method, compile_path(API_PREFIX + route.path)[0])
        for route in uploads.router.routes
        if isinstance(route, APIRoute) and route.endpoint is uploads.put_upload
        for method in route.methods
    ]


def create_app(
    settings: Settings | None = None,
    *,
    store: ArtifactStore | None = None,
    dispatcher: Dispatcher | None = None,
    dashboard_dir: Path | None = None,
    health_probe: HealthProbe | None = None,
    warm: bool = False,
) -> FastAPI:
    """The app for `settings` (default: `get_settings()`), storing files in `store` (default:
    a LocalArtifactStore at settings.artifacts_dir), queueing runs with `dispatcher`
    (default: one that refuses with 503 until a queue is plugged in) and reporting the
    queue's health from `health_probe` (default: not watched). `warm`: pay the first
    requests' costs at startup (`warm_up`; the deployed app does, tests that make an app each
    need not)."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.ensure_dirs()
        set_thread_limit()
        if warm:
            warm_up(app)
        yield

    app = MarkerflowApp(
        title="markerflow",
        summary="Markerless motion capture: videos in, OpenSim kinematics out",
        version=pipeline_version(),
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url=None,
        redoc_url=None,
        lifespan=lifespan,
        # FastAPI's native telemetry takes opentelemetry-api 1.46's deferred logger provider
        # (moved to opentelemetry.logs) for a configured one, and so instrumented every
        # request with no SDK to send to. Tracing and metrics still turn on with a provider.
        telemetry={"logs": False},
    )
    app.state.settings = settings
    app.state.db_gate = DbGate()
    app.state.store = store if store is not None else LocalArtifactStore.from_settings(settings)
    app.state.dispatcher = dispatcher if dispatcher is not None else UnconfiguredDispatcher()
    app.state.health_probe = health_probe or NoProbe()
    app.state.auth_limiter = FailedAuthLimiter(settings.auth_failures_per_minute, window_s=60.0)
    app.state.token_cache = TokenCache()
    install_error_handlers(app)
    app.include_router(api_router())
    app.include_router(geometry.router)  # outside /api: public and cacheable
    install_openapi(app, settings)

    static_dir = dashboard_dir or STATIC_DIR
    install_docs(app, static_dir)
    mount_dashboard(app, static_dir)
    # Innermost: the polled GETs it answers still pass the input policy and get the headers.
    install_polled_reads(app, API_PREFIX)
    # Added last, so outermost of the app's own: the policy sees every request first. The
    # security headers wrap even the server-error middleware (MarkerflowApp), so every
    # response, the policy's refusals and a 500 included, gets them.
    app.add_middleware(
        InputPolicy,
        max_json_bytes=settings.max_json_bytes,
        max_json_depth=settings.max_json_depth,
        streamed=_upload_routes(),
    )

    return app
