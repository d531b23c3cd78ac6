"""The current user's API tokens: issue (shown once), list, revoke."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from services.api.deps import CurrentUser, DbSessionDep, PathId, db_call
from services.api.errors import not_found
from services.api.schemas.common import Page
from services.api.schemas.users import TokenCreate, TokenIssued, TokenPublic
from services.db import accounts

router = APIRouter(prefix="/auth", tags=["auth"])


@router.post("/tokens", response_model=TokenIssued, status_code=status.HTTP_201_CREATED)
def create_token(body: TokenCreate, user: CurrentUser, db: DbSessionDep) -> TokenIssued:
    issued = accounts.create_token(db, user, name=body.name)
    db.commit()
    return TokenIssued(
        **TokenPublic.model_validate(issued.token).model_dump(), token=issued.plaintext
    )


@router.get("/tokens", response_model=Page[TokenPublic])
async def list_tokens(request: Request, user: CurrentUser, db: DbSessionDep) -> Page[TokenPublic]:
    rows = await db_call(request, accounts.list_tokens, db, user_id=user.id)
    data = [TokenPublic.model_validate(t) for t in rows]
    return Page(data=data, count=len(data))


@router.delete("/tokens/{token_id}", status_code=status.HTTP_204_NO_CONTENT)
def revoke_token(token_id: PathId, user: CurrentUser, db: DbSessionDep) -> Response:
    if not accounts.revoke_token(db, user_id=user.id, token_id=token_id):
        raise not_found("token", token_id)
    db.commit()
    return Response(status_code=status.HTTP_204_NO_CONTENT)
