"""Dependencies shared by the routers: settings, database session, store, dispatcher, the
current user, paging, and the ownership checks (another user's id answers 404).

A GET only reads (a few short, indexed queries) in an autocommit session: no BEGIN/ROLLBACK.
Each piece of its database work (`db_call`) runs right on the event loop on SQLite, which
answers in-process, and on a thread on PostgreSQL, where a query waits on the server and the
loop must go on serving meanwhile. The dependencies and read routes are async, so that is
the only thread hop a request makes (a plain `def` dependency took one each). Other methods
run their database work on threads, as sync routes do.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from datetime import datetime
from functools import partial
from typing import Annotated, Any, TypeVar

import anyio
import anyio.to_thread
from fastapi import Depends, Path, Query, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from services.api.auth_limit import FailedAuthLimiter
from services.api.db_gate import DbGate, DbLease
from services.api.errors import ApiError, not_found
from services.api.schemas.common import MAX_ID
from services.api.token_cache import TokenCache
from services.db import accounts, batches, capture, runs, subjects
from services.db.base import utcnow
from services.db.engine import get_sessionmaker
from services.db.paging import MAX_LIMIT
from services.db.tables import Artifact, Batch, CaptureSession, Run, Subject, Trial, User
from services.queue_contract import Dispatcher
from services.settings import Settings
from services.storage import ArtifactStore

T = TypeVar("T")

#: Requests whose database work runs on the event loop, in an autocommit session.
READ_METHODS = frozenset({"GET", "HEAD"})


# The dependencies that do no I/O are `async def` too: FastAPI runs a plain `def` one on a
# thread, a hop there and back that costs more than the function.


async def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def reads_only(request: Request) -> bool:
    return request.method in READ_METHODS


def reads_on_loop(settings: Settings) -> bool:
    """Whether a GET's queries run on the event loop: only where the database is a file."""
    return settings.database_url.startswith("sqlite")


async def get_db(request: Request, settings: SettingsDep) -> AsyncIterator[Session]:
    """One session per request, inside the app's DbGate (see services.api.db_gate).
    CRUD functions flush; routes commit what they change."""
    gate: DbGate = request.app.state.db_gate
    async with gate.held() as lease:
        request.state.db_lease = lease
        reads = reads_only(request)
        request.state.db_inline = reads and reads_on_loop(settings)
        session = get_sessionmaker(settings.database_url, autocommit=reads)()
        try:
            yield session
        finally:
            if reads:
                session.close()  # no transaction is open: nothing to roll back, no I/O
            else:
                # Closing may roll back (I/O): off the loop, on a thread of its own, and to
                # the end even if the client went away, so the connection returns to the pool.
                with anyio.CancelScope(shield=True):
                    await anyio.to_thread.run_sync(session.close, limiter=anyio.CapacityLimiter(1))


DbSessionDep = Annotated[Session, Depends(get_db)]


async def db_call(request: Request, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """`fn(*args, **kwargs)` with this request's session: right here for a GET on SQLite,
    else on a thread (needs DbSessionDep resolved first)."""
    if request.state.db_inline:
        return fn(*args, **kwargs)
    return await anyio.to_thread.run_sync(partial(fn, *args, **kwargs))


def db_lease(request: Request) -> DbLease:
    """This request's place in the DbGate (needs DbSessionDep resolved first)."""
    return request.state.db_lease


async def get_store(request: Request) -> ArtifactStore:
    return request.app.state.store


StoreDep = Annotated[ArtifactStore, Depends(get_store)]


async def get_dispatcher(request: Request) -> Dispatcher:
    return request.app.state.dispatcher


DispatcherDep = Annotated[Dispatcher, Depends(get_dispatcher)]


# --- auth ---------------------------------------------------------------------------------

_bearer = HTTPBearer(auto_error=False, description="an API token: `Authorization: Bearer mf_...`")


def _unauthorized(message: str) -> ApiError:
    return ApiError(
        status.HTTP_401_UNAUTHORIZED,
        "authorization",
        message,
        headers={"WWW-Authenticate": "Bearer"},
    )


def _too_many(wait_s: int) -> ApiError:
    return ApiError(
        status.HTTP_429_TOO_MANY_REQUESTS,
        "authorization",
        f"too many failed authentications from this address; retry in {wait_s} s",
        headers={"Retry-After": str(wait_s)},
    )


def _touch(db: Session, token_id: int, now: datetime) -> None:
    accounts.touch_token_id(db, token_id, now)
    db.commit()


async def get_current_user(
    request: Request,
    db: DbSessionDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> User:
    if credentials is None:
        raise _unauthorized("missing bearer token (send `Authorization: Bearer <token>`)")
    plaintext = credentials.credentials
    digest = accounts.hash_token(plaintext)
    cache: TokenCache = request.app.state.token_cache
    cached = cache.get(digest)
    user: User | None = None
    if cached is not None:
        if await db_call(request, accounts.token_is_live, db, cached.token_id):
            user = cached.user()
        else:  # revoked since it was cached: the full lookup below refuses it
            cache.forget(digest)
    if user is None:
        # A live token is refused only if its own prefix kept failing from this address (a
        # cached one never is); others' failures only turn their 401s into 429s. See
        # services.api.auth_limit.
        limiter: FailedAuthLimiter = request.app.state.auth_limiter
        client = request.client.host if request.client else "unknown"
        prefix = plaintext[: accounts.DISPLAY_PREFIX_LEN]
        if (wait_s := limiter.retry_after_s(client, prefix)) is not None:
            raise _too_many(wait_s)
        token = await db_call(request, accounts.find_live_token, db, plaintext)
        if token is None:
            wait_s = limiter.retry_after_s(client)
            limiter.failed(client, prefix)
            if wait_s is not None:
                raise _too_many(wait_s)
            raise _unauthorized("invalid or revoked token")
        cached, user = cache.put(digest, token), token.user
    # Which token asked: signed video links are bound to it (services.api.routes.media).
    request.state.token_id = cached.token_id
    now = utcnow()
    if accounts.touch_due(cached.last_used_at, now):
        # A write, at most once a minute per token: on a thread even for a GET, as it may
        # wait for SQLite's write lock.
        await anyio.to_thread.run_sync(_touch, db, cached.token_id, now)
        cache.touched(digest, now)
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


async def get_admin(user: CurrentUser) -> User:
    if not user.is_admin:
        raise ApiError(status.HTTP_403_FORBIDDEN, "authorization", "admins only")
    return user


AdminUser = Annotated[User, Depends(get_admin)]


def require_admin_for(user: User, field: str) -> None:
    """403 unless `user` is an admin; `field` names the option that needs it."""
    if not user.is_admin:
        raise ApiError(status.HTTP_403_FORBIDDEN, field, "only admins may set this")


# --- paging -------------------------------------------------------------------------------


class Paging:
    def __init__(self, offset: int, limit: int) -> None:
        self.offset = offset
        self.limit = limit


async def paging(
    skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_LIMIT)] = 100,
) -> Paging:
    return Paging(skip, limit)


PagingDep = Annotated[Paging, Depends(paging)]


# --- ownership ----------------------------------------------------------------------------

PathId = Annotated[int, Path(ge=1, le=MAX_ID)]


async def owned_subject(
    request: Request, subject_id: PathId, db: DbSessionDep, user: CurrentUser
) -> Subject:
    find = subjects.get_owned_subject
    subject = await db_call(request, find, db, owner_id=user.id, subject_id=subject_id)
    if subject is None:
        raise not_found("subject", subject_id)
    return subject


async def owned_session(
    request: Request, session_id: PathId, db: DbSessionDep, user: CurrentUser
) -> CaptureSession:
    find = capture.get_owned_session
    session = await db_call(request, find, db, owner_id=user.id, session_id=session_id)
    if session is None:
        raise not_found("session", session_id)
    return session


async def owned_trial(
    request: Request, trial_id: PathId, db: DbSessionDep, user: CurrentUser
) -> Trial:
    find = capture.get_owned_trial
    trial = await db_call(request, find, db, owner_id=user.id, trial_id=trial_id)
    if trial is None:
        raise not_found("trial", trial_id)
    return trial


async def owned_run(request: Request, run_id: PathId, db: DbSessionDep, user: CurrentUser) -> Run:
    run = await db_call(request, runs.get_owned_run, db, owner_id=user.id, run_id=run_id)
    if run is None:
        raise not_found("run", run_id)
    return run


def _owned_artifact(db: Session, owner_id: int, artifact_id: int) -> Artifact | None:
    artifact = db.get(Artifact, artifact_id)
    if (
        artifact is None
        or runs.get_owned_run(db, owner_id=owner_id, run_id=artifact.run_id) is None
    ):
        return None
    return artifact


async def owned_artifact(
    request: Request, artifact_id: PathId, db: DbSessionDep, user: CurrentUser
) -> Artifact:
    artifact = await db_call(request, _owned_artifact, db, user.id, artifact_id)
    if artifact is None:
        raise not_found("artifact", artifact_id)
    return artifact


def _visible_batch(db: Session, user: User, batch_id: int) -> Batch | None:
    if user.is_admin:
        return db.get(Batch, batch_id)
    return batches.get_owned_batch(db, owner_id=user.id, batch_id=batch_id)


async def visible_batch(
    request: Request, batch_id: PathId, db: DbSessionDep, user: CurrentUser
) -> Batch:
    """The user's batch; admins see every batch."""
    batch = await db_call(request, _visible_batch, db, user, batch_id)
    if batch is None:
        raise not_found("batch", batch_id)
    return batch


OwnedSubject = Annotated[Subject, Depends(owned_subject)]
OwnedSession = Annotated[CaptureSession, Depends(owned_session)]
OwnedTrial = Annotated[Trial, Depends(owned_trial)]
OwnedRun = Annotated[Run, Depends(owned_run)]
OwnedArtifact = Annotated[Artifact, Depends(owned_artifact)]
VisibleBatch = Annotated[Batch, Depends(visible_batch)]
