"""The users of recently seen API tokens, per API process.

Every request authenticates. Loading the token and its user through the ORM was the
costliest query of a dashboard's GET; with this cache a token seen in the last `ttl_s`
seconds costs one indexed check that it is still live (`accounts.token_is_live`), so a
revoked or deleted token is refused on its next request, as before. Only the user's own
fields (`email`, `is_admin`) may be up to `ttl_s` old.

Each request gets its own detached `User` built from the cached fields (never a shared
instance, which two sessions could not both hold).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from datetime import datetime

from sqlalchemy.orm import make_transient_to_detached

from services.db.tables import ApiToken, User

#: How long a token's user fields are trusted without reloading them.
TTL_S = 10.0
#: Tokens kept at most; past this the cache starts afresh (bounded memory).
MAX_TOKENS = 10_000


@dataclass(frozen=True)
class CachedToken:
    token_id: int
    last_used_at: datetime | None
    user_id: int
    email: str
    is_admin: bool
    user_created_at: datetime
    expires_at: float

    def user(self) -> User:
        """A detached User with every column loaded, this request's own."""
        user = User(
            id=self.user_id,
            email=self.email,
            is_admin=self.is_admin,
            created_at=self.user_created_at,
        )
        make_transient_to_detached(user)
        return user


class TokenCache:
    def __init__(self, ttl_s: float = TTL_S, max_tokens: int = MAX_TOKENS) -> None:
        self.ttl_s = ttl_s
        self.max_tokens = max_tokens
        self._tokens: dict[str, CachedToken] = {}
        self._lock = threading.Lock()

    def get(self, digest: str) -> CachedToken | None:
        entry = self._tokens.get(digest)
        if entry is None or entry.expires_at < time.monotonic():
            return None
        return entry

    def put(self, digest: str, token: ApiToken) -> CachedToken:
        user = token.user
        entry = CachedToken(
            token_id=token.id,
            last_used_at=token.last_used_at,
            user_id=user.id,
            email=user.email,
            is_admin=user.is_admin,
            user_created_at=user.created_at,
            expires_at=time.monotonic() + self.ttl_s,
        )
        with self._lock:
            if len(self._tokens) >= self.max_tokens:
                self._tokens.clear()
            self._tokens[digest] = entry
        return entry

    def touched(self, digest: str, when: datetime) -> None:
        with self._lock:
            entry = self._tokens.get(digest)
            if entry is not None:
                self._tokens[digest] = replace(entry, last_used_at=when)

    def forget(self, digest: str) -> None:
        with self._lock:
            self._tokens.pop(digest, None)
