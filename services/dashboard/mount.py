"""Serving the built dashboard from the API process.

`mount_dashboard(app)` serves `static/assets/` at `/assets` and answers every other GET of a
path outside `/api` and `/assets` with `static/index.html`, so the browser-side router owns
paths like `/sessions` or `/trials/3` (a reload or a shared link opens the right page). The
API's own routes, registered first, always win; unknown `/api/...` paths keep the API's JSON
404. Until `make setup` has built the dashboard, those pages answer 503 saying how to build it.
`/geometry` (the bone meshes, services.api.routes.geometry) is kept out of the page too.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, Response
from starlette.routing import Match, Route
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

STATIC_DIR = Path(__file__).resolve().parent / "static"
ASSETS_PATH = "/assets"
#: Paths (and everything under them) never answered with the dashboard's page.
RESERVED = ("/api", ASSETS_PATH, "/geometry")

# Scripts, styles and connections from this origin only: the token lives in sessionStorage,
# so no inline or third-party script may ever run next to it. blob: is for downloads.
CONTENT_SECURITY_POLICY = "; ".join(
    [
        "default-src 'self'",
        "script-src 'self'",
        "style-src 'self'",
        "img-src 'self' data: blob:",
        "connect-src 'self'",
        "object-src 'none'",
        "base-uri 'none'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ]
)
HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    # Asset names carry no content hash: revalidate (ETag) so an upgrade is seen at once.
    "Cache-Control": "no-cache",
}

NOT_BUILT = """<!doctype html><meta charset="utf-8"><title>markerflow</title>
<h1>The dashboard is not built</h1>
<p>Run <code>make setup</code>, or <code>npm ci &amp;&amp; npm run build</code> in
<code>services/dashboard/web</code>, then reload. The REST API works meanwhile:
<a href="/docs">/docs</a>.</p>
"""


class _Assets(StaticFiles):
    """StaticFiles with the dashboard's headers on every file, answering 404 (not 500) while
    the dashboard is not built."""

    async def check_config(self) -> None:
        if self.directory is not None and Path(self.directory).is_dir():
            await super().check_config()

    def file_response(self, *args: Any, **kwargs: Any) -> Response:
        response = super().file_response(*args, **kwargs)
        response.headers.update(HEADERS)
        return response


class _PageRoute(Route):
    """Matches GET/HEAD of any path outside the reserved prefixes; nothing else, so other
    methods and API paths fall through to the API's own 404/405 answers."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        if scope["type"] != "http" or scope["method"] not in ("GET", "HEAD"):
            return Match.NONE, {}
        path: str = scope["path"]
        if any(path == p or path.startswith(p + "/") for p in RESERVED):
            return Match.NONE, {}
        return super().matches(scope)


def _page_endpoint(static_dir: Path) -> Callable[[Request], Awaitable[Response]]:
    index = static_dir / "index.html"

    async def page(request: Request) -> Response:
        if not index.is_file():
            return HTMLResponse(NOT_BUILT, status_code=503, headers={"Cache-Control": "no-store"})
        return FileResponse(index, media_type="text/html", headers=HEADERS)

    return page


def _drop_root_placeholder(app: FastAPI) -> None:
    """Remove a GET `/` route (create_app's redirect to /docs, kept until the dashboard)."""
    app.router.routes[:] = [
        r
        for r in app.router.routes
        if not (getattr(r, "path", None) == "/" and "GET" in (getattr(r, "methods", None) or ()))
    ]


def mount_dashboard(app: FastAPI, static_dir: Path = STATIC_DIR) -> None:
    """Serve the dashboard built in `static_dir` at `/`. Call it after the API routers are
    included. Idempotent; replaces a placeholder GET `/` route."""
    if getattr(app.state, "dashboard_mounted", False):
        return
    _drop_root_placeholder(app)
    app.mount(
        ASSETS_PATH,
        _Assets(directory=static_dir / "assets", check_dir=False),
        name="dashboard-assets",
    )
    app.router.routes.append(
        _PageRoute("/{path:path}", _page_endpoint(static_dir), methods=["GET", "HEAD"])
    )
    app.state.dashboard_mounted = True
