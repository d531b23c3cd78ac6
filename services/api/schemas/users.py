from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BaseModel, Field, StrictBool

from services.api.schemas.common import NOT_BLANK, SAFE_TEXT, SPACE, PublicModel

MAX_TOKEN_NAME = 100
MAX_EMAIL = 320
#: 1-100 characters, at least one not white space (stored stripped).
TokenName = Annotated[
    str, Field(min_length=1, max_length=MAX_TOKEN_NAME, pattern=NOT_BLANK), SAFE_TEXT
]
_ATOM = rf"[^@{SPACE}\x00]+"
#: something@some.where with no white space; services.db.accounts.normalize_email then
#: lower-cases it.
Email = Annotated[
    str,
    Field(
        min_length=5,
        max_length=MAX_EMAIL,
        pattern=rf"^{_ATOM}@{_ATOM}\.{_ATOM}$",
        description="an address such as ada@example.org, without white space; stored lower-case",
    ),
    SAFE_TEXT,
]


class UserPublic(PublicModel):
    id: int
    email: str
    is_admin: bool
    created_at: datetime


class UserCreate(BaseModel):
    email: Email
    is_admin: StrictBool = False
    token_name: TokenName = "default"


class TokenCreate(BaseModel):
    name: TokenName


class TokenPublic(PublicModel):
    id: int
    name: str
    prefix: str
    created_at: datetime
    last_used_at: datetime | None
    revoked_at: datetime | None


class TokenIssued(TokenPublic):
    token: str = Field(description="the bearer token; shown only once")


class UserCreated(UserPublic):
    token: TokenIssued
