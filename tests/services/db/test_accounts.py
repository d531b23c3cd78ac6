from __future__ import annotations

import hashlib
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session

from services.db.accounts import (
    TOKEN_TOUCH_INTERVAL,
    authenticate_token,
    create_token,
    create_user,
    create_user_with_token,
    list_tokens,
    revoke_token,
    token_is_live,
)
from services.db.errors import ConflictError, FieldValidationError
from services.db.tables import ApiToken, User


def test_issued_token_authenticates_and_is_stored_only_as_hash(db: Session) -> None:
    user, issued = create_user_with_token(db, email="Ada@Example.org", token_name="laptop")

    assert user.email == "ada@example.org"
    assert issued.plaintext.startswith("mf_")
    assert issued.token.prefix == issued.plaintext[:8]
    assert issued.token.token_hash == hashlib.sha256(issued.plaintext.encode()).hexdigest()
    rows = db.execute(select(ApiToken.token_hash, ApiToken.prefix, ApiToken.name)).all()
    assert rows and all(issued.plaintext not in row for row in rows)

    assert issued.token.last_used_at is None
    assert authenticate_token(db, issued.plaintext) == user
    assert issued.token.last_used_at is not None
    assert issued.token.last_used_at.tzinfo is not None


def test_last_used_at_is_rewritten_at_most_once_per_interval(db: Session, owner: User) -> None:
    issued = create_token(db, owner, name="poller")
    first = datetime(2026, 1, 1, 12, 0, tzinfo=UTC)
    assert authenticate_token(db, issued.plaintext, now=first) == owner
    db.commit()

    # A poller's next requests change nothing, so they stay read-only transactions.
    soon = first + TOKEN_TOUCH_INTERVAL - timedelta(seconds=1)
    assert authenticate_token(db, issued.plaintext, now=soon) == owner
    db.expire_all()
    assert db.get(ApiToken, issued.token.id).last_used_at == first

    later = first + TOKEN_TOUCH_INTERVAL
    assert authenticate_token(db, issued.plaintext, now=later) == owner
    db.commit()
    db.expire_all()
    assert db.get(ApiToken, issued.token.id).last_used_at == later


@pytest.mark.parametrize(
    "mutate",
    [
        lambda t: t[:-1] + ("A" if t[-1] != "A" else "B"),
        lambda t: t[:8],
        lambda t: "",
        lambda t: "x" * 10_000,
    ],
)
def test_wrong_or_malformed_token_is_refused(db: Session, owner: User, mutate) -> None:
    issued = create_token(db, owner, name="ci")
    assert authenticate_token(db, mutate(issued.plaintext)) is None
    assert issued.token.last_used_at is None


def test_revoked_token_is_refused(db: Session, owner: User, stranger: User) -> None:
    keep = create_token(db, owner, name="keep")
    drop = create_token(db, owner, name="drop")

    assert not revoke_token(db, user_id=stranger.id, token_id=drop.token.id)
    assert authenticate_token(db, drop.plaintext) == owner
    assert revoke_token(db, user_id=owner.id, token_id=drop.token.id)

    assert authenticate_token(db, drop.plaintext) is None
    assert authenticate_token(db, keep.plaintext) == owner
    assert [t.name for t in list_tokens(db, user_id=owner.id)] == ["keep", "drop"]


def test_duplicate_email_is_a_conflict_naming_the_field(db: Session, owner: User) -> None:
    with pytest.raises(ConflictError) as caught:
        create_user(db, email=owner.email.upper())
    assert caught.value.field == "email"


@pytest.mark.parametrize("email", ["", "no-at-sign", "a@nodot", "a b@example.org"])
def test_malformed_email_names_the_field(db: Session, email: str) -> None:
    with pytest.raises(FieldValidationError) as caught:
        create_user(db, email=email)
    assert caught.value.field == "email"


def test_token_name_is_validated(db: Session, owner: User) -> None:
    with pytest.raises(FieldValidationError) as caught:
        create_token(db, owner, name="  ")
    assert caught.value.field == "name"


def test_token_is_live_until_revoked(db: Session, owner: User) -> None:
    issued = create_token(db, owner, name="dashboard")
    assert token_is_live(db, issued.token.id)
    assert revoke_token(db, user_id=owner.id, token_id=issued.token.id)
    assert not token_is_live(db, issued.token.id)
    assert not token_is_live(db, issued.token.id + 10_000)
