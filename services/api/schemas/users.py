from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from services.api.schemas.common import PublicModel, Text


class UserPublic(PublicModel):
    id: int
    email: str
    is_admin: bool
    created_at: datetime


class UserCreate(BaseModel):
    email: Text = Field(max_length=320)
    is_admin: bool = False
    token_name: Text = Field(default="default", max_length=100)


class TokenCreate(BaseModel):
    name: Text = Field(max_length=100)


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
