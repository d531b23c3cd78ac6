"""Users: who am I, and (admins) list and create accounts."""

from __future__ import annotations

from fastapi import APIRouter, Request, status
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.api.deps import AdminUser, CurrentUser, DbSessionDep, Paging, PagingDep, db_call
from services.api.schemas.common import Page
from services.api.schemas.users import TokenIssued, TokenPublic, UserCreate, UserCreated, UserPublic
from services.db import accounts
from services.db.tables import User

router = APIRouter(prefix="/users", tags=["users"])


@router.get("/me", response_model=UserPublic)
async def read_me(user: CurrentUser) -> User:
    return user


def _users(db: Session, paging: Paging) -> Page[UserPublic]:
    count = db.scalar(select(func.count()).select_from(User)) or 0
    rows = db.scalars(select(User).order_by(User.id).offset(paging.offset).limit(paging.limit))
    return Page(data=[UserPublic.model_validate(u) for u in rows], count=count)


@router.get("", response_model=Page[UserPublic])
async def list_users(
    request: Request, admin: AdminUser, db: DbSessionDep, paging: PagingDep
) -> Page[UserPublic]:
    """Every account (admins only)."""
    return await db_call(request, _users, db, paging)


@router.post("", response_model=UserCreated, status_code=status.HTTP_201_CREATED)
def create_user(body: UserCreate, admin: AdminUser, db: DbSessionDep) -> UserCreated:
    """A new account and its first token (admins only). The token is shown only here."""
    user, issued = accounts.create_user_with_token(
        db, email=body.email, token_name=body.token_name, is_admin=body.is_admin
    )
    db.commit()
    token = TokenIssued(
        **TokenPublic.model_validate(issued.token).model_dump(), token=issued.plaintext
    )
    return UserCreated(**UserPublic.model_validate(user).model_dump(), token=token)
