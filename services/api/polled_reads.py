"""The GETs dashboards poll, answered without FastAPI's routing and dependencies.

A lab's dashboards poll `GET /runs/{id}`, `/trials/{id}/runs`, `/sessions` and `/users/me`
about once a second each. Through FastAPI one cost 3-6 ms of CPU: route matching, solving
six dependencies, ORM statements, validating the response model, and two thread hops. This
middleware answers the plain, successful case of those requests itself: one thread hop (none
on SQLite), driver SQL (services.db.polled_reads), the route's response model validated and
dumped by pydantic as FastAPI does, so the body is the same bytes.

Anything else goes on to FastAPI untouched: a query string, HEAD, a token the token cache
has not seen (FastAPI's full lookup fills it), an address the failed-auth limiter holds, a
token due its once-a-minute `last_used_at` touch, a token no longer live (the first statement
checks it, so a revoked token is refused on its next request), a row that is not the user's
(404), an empty page, a database error. Those answers, their bodies and their side effects
(the cache dropping a revoked token, the touch) stay FastAPI's own. The routes stay declared
in FastAPI, which documents them (OpenAPI) and serves every request this one passes on.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any, Final

import anyio.to_thread
from fastapi.security.utils import get_authorization_scheme_param
from pydantic import TypeAdapter
from sqlalchemy import Connection
from sqlalchemy.exc import SQLAlchemyError
from starlette.types import ASGIApp, Receive, Scope, Send

from services.api.auth_limit import FailedAuthLimiter
from services.api.db_gate import DbGate
from services.api.deps import reads_on_loop
from services.api.schemas.common import MAX_ID, Page
from services.api.schemas.runs import RunPublic
from services.api.schemas.sessions import SessionPublic
from services.api.schemas.users import UserPublic
from services.api.token_cache import CachedToken, TokenCache
from services.db import accounts, polled_reads
from services.db.base import utcnow
from services.db.driver_sql import DriverReadError
from services.db.engine import get_read_engine
from services.settings import Settings

_ID = r"([1-9][0-9]{0,9})"
_RUN = TypeAdapter(RunPublic)
_RUN_PAGE = TypeAdapter(Page[RunPublic])
_SESSION_PAGE = TypeAdapter(Page[SessionPublic])
_USER = TypeAdapter(UserPublic)
JSON = b"application/json"


#: FastAPI answers instead: the token is not live (401; its cache entry is dropped there),
#: the row is not the user's (404), a page is empty, or the database failed.
PASS: Final = None


def _run(conn: Connection, token: CachedToken, run_id: int) -> bytes | None:
    run = polled_reads.owned_run(conn, token.token_id, token.user_id, run_id)
    return PASS if run is None else _RUN.dump_json(_RUN.validate_python(run), by_alias=True)


def _trial_runs(conn: Connection, token: CachedToken, trial_id: int) -> bytes | None:
    found = polled_reads.trial_runs(conn, token.token_id, token.user_id, trial_id)
    if found is None:
        return PASS
    page = _RUN_PAGE.validate_python({"data": found[0], "count": found[1]})
    return _RUN_PAGE.dump_json(page, by_alias=True)


def _sessions(conn: Connection, token: CachedToken, _id: int) -> bytes | None:
    found = polled_reads.sessions(conn, token.token_id, token.user_id)
    if found is None:
        return PASS
    page = _SESSION_PAGE.validate_python({"data": found[0], "count": found[1]})
    return _SESSION_PAGE.dump_json(page, by_alias=True)


def _me(conn: Connection, token: CachedToken, _id: int) -> bytes | None:
    if not polled_reads.token_live(conn, token.token_id):
        return PASS
    user = {
        "id": token.user_id,
        "email": token.email,
        "is_admin": token.is_admin,
        "created_at": token.user_created_at,
    }
    return _USER.dump_json(_USER.validate_python(user), by_alias=True)


Read = Callable[[Connection, CachedToken, int], bytes | None]


@dataclass(frozen=True)
class _Route:
    pattern: re.Pattern[str]
    read: Read


def _routes(api_prefix: str) -> tuple[_Route, ...]:
    p = re.escape(api_prefix)
    return (
        _Route(re.compile(rf"{p}/runs/{_ID}"), _run),
        _Route(re.compile(rf"{p}/trials/{_ID}/runs"), _trial_runs),
        _Route(re.compile(rf"{p}/sessions()"), _sessions),
        _Route(re.compile(rf"{p}/users/me()"), _me),
    )


def _bearer(scope: Scope) -> str | None:
    """The credentials FastAPI's HTTPBearer would read from the first Authorization header."""
    for name, value in scope["headers"]:
        if name == b"authorization":
            scheme, credentials = get_authorization_scheme_param(value.decode("latin-1"))
            return credentials if scheme.lower() == "bearer" and credentials else None
    return None


class PolledReads:
    """The middleware; its state is the app's own (create_app's), shared with FastAPI's path."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        api_prefix: str,
        settings: Settings,
        db_gate: DbGate,
        token_cache: TokenCache,
        auth_limiter: FailedAuthLimiter,
    ) -> None:
        self.app = app
        self.routes = _routes(api_prefix)
        self.settings = settings
        self.db_gate = db_gate
        self.token_cache = token_cache
        self.auth_limiter = auth_limiter
        self.inline = reads_on_loop(settings)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        body = await self._answer(scope) if _candidate(scope) else PASS
        if body is PASS:
            await self.app(scope, receive, send)
            return
        headers = [(b"content-length", str(len(body)).encode()), (b"content-type", JSON)]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    async def _answer(self, scope: Scope) -> bytes | None:
        path: str = scope["path"]
        for route in self.routes:
            if (match := route.pattern.fullmatch(path)) is not None:
                break
        else:
            return PASS
        row_id = int(match.group(1) or 0)
        credentials = _bearer(scope)
        if row_id > MAX_ID or credentials is None:
            return PASS
        digest = accounts.hash_token(credentials)
        token = self.token_cache.get(digest)
        client = scope["client"][0] if scope.get("client") else "unknown"
        if (
            token is None
            or self.auth_limiter.retry_after_s(client) is not None
            or accounts.touch_due(token.last_used_at, utcnow())
        ):
            return PASS
        work = partial(self._read, route.read, token, row_id)
        async with self.db_gate.held():
            try:
                body = work() if self.inline else await anyio.to_thread.run_sync(work)
            except (DriverReadError, SQLAlchemyError, ValueError):
                # A database error, or a row that will not validate or encode: FastAPI meets
                # the same and answers it as it always has.
                return PASS
        return body

    def _read(self, read: Read, token: CachedToken, row_id: int) -> bytes | None:
        with get_read_engine(self.settings.database_url).connect() as conn:
            return read(conn, token, row_id)


def _candidate(scope: Scope) -> bool:
    return (
        scope["type"] == "http"
        and scope["method"] == "GET"
        and not scope.get("query_string")
        and not scope.get("root_path")
    )


def install_polled_reads(app: Any, api_prefix: str) -> None:
    """Add the middleware to `app` (a FastAPI app whose state create_app has filled)."""
    state = app.state
    app.add_middleware(
        PolledReads,
        api_prefix=api_prefix,
        settings=state.settings,
        db_gate=state.db_gate,
        token_cache=state.token_cache,
        auth_limiter=state.auth_limiter,
    )
