"""The per-process token cache (services.api.token_cache): a token seen lately costs one
liveness check, and whatever the data layer does to it takes effect on the next request."""

from __future__ import annotations

from fastapi.testclient import TestClient
from sqlalchemy import delete, update

from services.api.token_cache import TokenCache
from services.db import accounts
from services.db.engine import session_scope
from services.db.tables import User
from tests.services.api.factory import API, Account, Api


def test_a_cached_token_of_a_deleted_user_answers_401(api: Api) -> None:
    gone = api.account()
    assert api.client.get(f"{API}/users/me", headers=gone.headers).status_code == 200
    with session_scope(api.database_url) as db:  # its tokens go with it (ON DELETE CASCADE)
        db.execute(delete(User).where(User.id == gone.id))
    assert api.client.get(f"{API}/users/me", headers=gone.headers).status_code == 401


def test_user_fields_are_at_most_ttl_old(api: Api, alice: Account) -> None:
    app = api.client.app
    app.state.token_cache = TokenCache(ttl_s=0.0)  # every request reloads the user
    assert api.ok(api.client.get(f"{API}/users/me", headers=alice.headers))["is_admin"] is False
    with session_scope(api.database_url) as db:
        db.execute(update(User).where(User.id == alice.id).values(is_admin=True))
    assert api.ok(api.client.get(f"{API}/users/me", headers=alice.headers))["is_admin"] is True


def test_each_request_gets_its_own_user(api: Api, alice: Account) -> None:
    cache: TokenCache = api.client.app.state.token_cache
    api.ok(api.client.get(f"{API}/users/me", headers=alice.headers))
    entry = cache.get(accounts.hash_token(alice.token))
    assert entry is not None and entry.user_id == alice.id
    first, second = entry.user(), entry.user()
    assert first is not second and first.email == second.email


def test_the_cache_is_bounded(client: TestClient) -> None:
    cache = TokenCache(max_tokens=2)
    with session_scope(client.app.state.settings.database_url) as db:
        _, issued = accounts.create_user_with_token(db, email="bounded@x.org")
        for digest in ("a", "b", "c"):
            cache.put(digest, issued.token)
    assert cache.get("a") is None and cache.get("c") is not None
