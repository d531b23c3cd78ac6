"""Dependencies shared by the routers: settings, database session, store, dispatcher, the
current user, paging, and the ownership checks (another user's id answers 404)."""

from __future__ import annotations

from collections.abc import AsyncIterator
from typing import Annotated

import anyio
import anyio.to_thread
from fastapi import Depends, Path, Query, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from services.api.auth_limit import FailedAuthLimiter
from services.api.db_gate import DbGate, DbLease
from services.api.errors import ApiError, not_found
from services.api.schemas.common import MAX_ID
from services.db import accounts, batches, capture, runs, subjects
from services.db.engine import get_sessionmaker
from services.db.paging import MAX_LIMIT
from services.db.tables import Artifact, Batch, CaptureSession, Run, Subject, Trial, User
from services.queue_contract import Dispatcher
from services.settings import Settings
from services.storage import ArtifactStore


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


async def get_db(request: Request, settings: SettingsDep) -> AsyncIterator[Session]:
    """One session per request, inside the app's DbGate (see services.api.db_gate).
    CRUD functions flush; routes commit what they change."""
    gate: DbGate = request.app.state.db_gate
    async with gate.held() as lease:
        request.state.db_lease = lease
        session = get_sessionmaker(settings.database_url)()
        try:
            yield session
        finally:
            # Closing may roll back (I/O): off the loop, on a thread of its own, and to the
            # end even if the client went away, so the connection returns to the pool.
            with anyio.CancelScope(shield=True):
                await anyio.to_thread.run_sync(session.close, limiter=anyio.CapacityLimiter(1))


SessionDep = Annotated[Session, Depends(get_db)]


def db_lease(request: Request) -> DbLease:
    """This request's place in the DbGate (needs SessionDep resolved first)."""
    return request.state.db_lease


def get_store(request: Request) -> ArtifactStore:
    return request.app.state.store


StoreDep = Annotated[ArtifactStore, Depends(get_store)]


def get_dispatcher(request: Request) -> Dispatcher:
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


def get_current_user(
    request: Request,
    db: SessionDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> User:
    limiter: FailedAuthLimiter = request.app.state.auth_limiter
    client = request.client.host if request.client else "unknown"
    if (wait_s := limiter.retry_after_s(client)) is not None:
        raise ApiError(
            status.HTTP_429_TOO_MANY_REQUESTS,
            "authorization",
            f"too many failed authentications from this address; retry in {wait_s} s",
            headers={"Retry-After": str(wait_s)},
        )
    if credentials is None:
        raise _unauthorized("missing bearer token (send `Authorization: Bearer <token>`)")
    user = accounts.authenticate_token(db, credentials.credentials)
    if user is None:
        limiter.failed(client)
        raise _unauthorized("invalid or revoked token")
    db.commit()  # keep last_used_at when it was touched; otherwise a no-op
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


def get_admin(user: CurrentUser) -> User:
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
    def __init__(
        self,
        skip: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
        limit: Annotated[int, Query(ge=1, le=MAX_LIMIT)] = 100,
    ) -> None:
        self.offset = skip
        self.limit = limit


PagingDep = Annotated[Paging, Depends()]


# --- ownership ----------------------------------------------------------------------------

PathId = Annotated[int, Path(ge=1, le=MAX_ID)]


def owned_subject(subject_id: PathId, db: SessionDep, user: CurrentUser) -> Subject:
    subject = subjects.get_owned_subject(db, owner_id=user.id, subject_id=subject_id)
    if subject is None:
        raise not_found("subject", subject_id)
    return subject


def owned_session(session_id: PathId, db: SessionDep, user: CurrentUser) -> CaptureSession:
    session = capture.get_owned_session(db, owner_id=user.id, session_id=session_id)
    if session is None:
        raise not_found("session", session_id)
    return session


def owned_trial(trial_id: PathId, db: SessionDep, user: CurrentUser) -> Trial:
    trial = capture.get_owned_trial(db, owner_id=user.id, trial_id=trial_id)
    if trial is None:
        raise not_found("trial", trial_id)
    return trial


def owned_run(run_id: PathId, db: SessionDep, user: CurrentUser) -> Run:
    run = runs.get_owned_run(db, owner_id=user.id, run_id=run_id)
    if run is None:
        raise not_found("run", run_id)
    return run


def owned_artifact(artifact_id: PathId, db: SessionDep, user: CurrentUser) -> Artifact:
    artifact = db.get(Artifact, artifact_id)
    if artifact is None or runs.get_owned_run(db, owner_id=user.id, run_id=artifact.run_id) is None:
        raise not_found("artifact", artifact_id)
    return artifact


def visible_batch(batch_id: PathId, db: SessionDep, user: CurrentUser) -> Batch:
    """The user's batch; admins see every batch."""
    batch = (
        db.get(Batch, batch_id)
        if user.is_admin
        else batches.get_owned_batch(db, owner_id=user.id, batch_id=batch_id)
    )
    if batch is None:
        raise not_found("batch", batch_id)
    return batch


OwnedSubject = Annotated[Subject, Depends(owned_subject)]
OwnedSession = Annotated[CaptureSession, Depends(owned_session)]
OwnedTrial = Annotated[Trial, Depends(owned_trial)]
OwnedRun = Annotated[Run, Depends(owned_run)]
OwnedArtifact = Annotated[Artifact, Depends(owned_artifact)]
VisibleBatch = Annotated[Batch, Depends(visible_batch)]
