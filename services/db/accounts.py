"""Users and their API tokens.

A token is `mf_` plus 43 random URL-safe characters. Only its sha256 is stored; the first
8 characters are kept in clear to list and find it. Like every CRUD module here, these
functions flush but never commit.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import bindparam, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from services.db.base import utcnow
from services.db.errors import ConflictError, FieldValidationError
from services.db.tables import ApiToken, User

TOKEN_PREFIX = "mf_"
DISPLAY_PREFIX_LEN = 8
MAX_TOKEN_LEN = 128
#: `last_used_at` is rewritten at most this often. Writing it on every request made each GET
#: a write transaction, and SQLite's single writer then serialised all readers under load.
TOKEN_TOUCH_INTERVAL = timedelta(minutes=1)


@dataclass(frozen=True)
class IssuedToken:
    """A freshly created token. `plaintext` exists only here: show it once, then drop it."""

    token: ApiToken
    plaintext: str


def hash_token(plaintext: str) -> str:
    return hashlib.sha256(plaintext.encode()).hexdigest()


def normalize_email(email: str) -> str:
    normalized = email.strip().lower()
    local, _, domain = normalized.partition("@")
    if not local or "." not in domain or len(normalized) > 320 or " " in normalized:
        raise FieldValidationError("email", f"not an email address: {email!r}")
    return normalized


def create_user(db: Session, *, email: str, is_admin: bool = False) -> User:
    """Raises ConflictError (field `email`) if the address is taken, case-insensitively."""
    normalized = normalize_email(email)
    if get_user_by_email(db, normalized) is not None:
        raise ConflictError("email", f"{normalized} is already registered")
    user = User(email=normalized, is_admin=is_admin)
    db.add(user)
    try:
        db.flush()
    except IntegrityError as exc:  # lost a race with another insert of the same email
        raise ConflictError("email", f"{normalized} is already registered") from exc
    return user


def get_user_by_email(db: Session, email: str) -> User | None:
    return db.scalar(select(User).where(User.email == email.strip().lower()))


def create_token(db: Session, user: User, *, name: str) -> IssuedToken:
    name = name.strip()
    if not name or len(name) > 100:
        raise FieldValidationError("name", "token name must be 1-100 characters")
    plaintext = TOKEN_PREFIX + secrets.token_urlsafe(32)
    token = ApiToken(
        user_id=user.id,
        name=name,
        token_hash=hash_token(plaintext),
        prefix=plaintext[:DISPLAY_PREFIX_LEN],
    )
    db.add(token)
    db.flush()
    return IssuedToken(token=token, plaintext=plaintext)


def create_user_with_token(
    db: Session, *, email: str, token_name: str = "default", is_admin: bool = False
) -> tuple[User, IssuedToken]:
    user = create_user(db, email=email, is_admin=is_admin)
    return user, create_token(db, user, name=token_name)


# Built once (it runs on every request): building it cost more than running it.
_LIVE_TOKENS = select(ApiToken).where(
    ApiToken.prefix == bindparam("prefix"), ApiToken.revoked_at.is_(None)
)


def find_live_token(db: Session, plaintext: str) -> ApiToken | None:
    """The live token `plaintext` is, with its user loaded (one query), or None (unknown,
    malformed or revoked). Candidates are found by their clear prefix; the hashes are
    compared in constant time."""
    if not plaintext.startswith(TOKEN_PREFIX) or len(plaintext) > MAX_TOKEN_LEN:
        return None
    digest = hash_token(plaintext)
    candidates = db.scalars(_LIVE_TOKENS, {"prefix": plaintext[:DISPLAY_PREFIX_LEN]})
    match: ApiToken | None = None
    for candidate in candidates:
        if hmac.compare_digest(candidate.token_hash, digest):
            match = candidate
    return match


def touch_due(last_used_at: datetime | None, now: datetime) -> bool:
    """Whether a token last used at `last_used_at` is to be touched: unset, or older than
    TOKEN_TOUCH_INTERVAL."""
    return last_used_at is None or now - last_used_at >= TOKEN_TOUCH_INTERVAL


def touch_token(db: Session, token: ApiToken, now: datetime) -> None:
    token.last_used_at = now
    db.flush()


def touch_token_id(db: Session, token_id: int, now: datetime) -> None:
    db.execute(update(ApiToken).where(ApiToken.id == token_id).values(last_used_at=now))


# Checked on every request whose token the API has seen lately (services.api.token_cache):
# as driver SQL it costs a third of an ORM query. Compiled once per dialect.
_LIVE_CHECK = text("SELECT 1 FROM api_tokens WHERE id = :token_id AND revoked_at IS NULL")
_live_check_sql: dict[tuple[str, str], tuple[str, bool]] = {}


def token_is_live(db: Session, token_id: int) -> bool:
    """Whether the token still exists and is not revoked (one indexed lookup)."""
    conn = db.connection()
    dialect = conn.dialect
    key = (dialect.name, dialect.driver)
    compiled = _live_check_sql.get(key)
    if compiled is None:
        c = _LIVE_CHECK.compile(dialect=dialect)
        compiled = _live_check_sql[key] = (str(c), c.positional)
    sql, positional = compiled
    params = (token_id,) if positional else {"token_id": token_id}
    return conn.exec_driver_sql(sql, params).first() is not None


def live_token_owner(db: Session, token_id: int) -> int | None:
    """The id of the user owning token `token_id` while it is live (not revoked), or None."""
    return db.scalar(
        select(ApiToken.user_id).where(ApiToken.id == token_id, ApiToken.revoked_at.is_(None))
    )


def authenticate_token(db: Session, plaintext: str, *, now: datetime | None = None) -> User | None:
    """The user owning this live token, or None (see find_live_token).

    The token's `last_used_at` is updated (flushed) only when it is older than
    TOKEN_TOUCH_INTERVAL, so most calls change nothing.
    """
    match = find_live_token(db, plaintext)
    if match is None:
        return None
    now = now or utcnow()
    if touch_due(match.last_used_at, now):
        touch_token(db, match, now)
    return match.user


def list_tokens(db: Session, *, user_id: int) -> list[ApiToken]:
    stmt = select(ApiToken).where(ApiToken.user_id == user_id).order_by(ApiToken.id)
    return list(db.scalars(stmt))


def revoke_token(db: Session, *, user_id: int, token_id: int) -> bool:
    """Revoke one of the user's tokens; False if it is not theirs or does not exist."""
    token = db.get(ApiToken, token_id)
    if token is None or token.user_id != user_id:
        return False
    if token.revoked_at is None:
        token.revoked_at = utcnow()
        db.flush()
    return True
