"""The failed-authentication limit punishes the guesser, not the lab: wrong tokens from an
address get 429 after the limit, and a valid token from that same address keeps getting
200, cached or not. Over real HTTP from 127.0.0.1, a rotating X-Forwarded-For changes nothing
unless the proxy is configured (`markerflow serve --forwarded-allow-ips`)."""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx
import uvicorn
from fastapi import FastAPI

from services.api.app import create_app
from services.composition import proxy_options
from services.db import accounts
from services.db.engine import session_scope
from services.processes import free_port
from services.queue_contract import RecordingDispatcher
from services.settings import Settings
from services.storage import LocalArtifactStore
from tests.services.api.factory import API, Account, Api

WRONG_TOKENS = 500


def _wrong() -> dict[str, str]:
    return {"Authorization": f"Bearer mf_{secrets.token_urlsafe(32)}"}


def _fresh_token(database_url: str) -> dict[str, str]:
    """A valid token no request has used yet (so not in the API's token cache)."""
    with session_scope(database_url) as db:
        _, issued = accounts.create_user_with_token(db, email=f"{secrets.token_hex(6)}@example.org")
    return {"Authorization": f"Bearer {issued.plaintext}"}


def test_a_valid_token_keeps_200_under_500_wrong_tokens_from_its_address(
    api: Api, alice: Account, database_url: str
) -> None:
    c = api.client
    limit = c.app.state.settings.auth_failures_per_minute
    assert WRONG_TOKENS > limit
    assert c.get(f"{API}/users/me", headers=alice.headers).status_code == 200
    wrong, valid = [], []
    for i in range(WRONG_TOKENS):
        wrong.append(c.get(f"{API}/subjects", headers=_wrong()).status_code)
        if i % 25 == 0:
            valid.append(c.get(f"{API}/subjects", headers=alice.headers).status_code)
    assert wrong[:limit] == [401] * limit
    assert set(wrong[limit:]) == {429}
    assert valid and set(valid) == {200}
    # A token first seen during the flood (not cached) is let in too.
    late = c.get(f"{API}/users/me", headers=_fresh_token(database_url))
    assert late.status_code == 200, late.text
    blocked = c.get(f"{API}/subjects", headers=_wrong())
    assert blocked.status_code == 429 and int(blocked.headers["retry-after"]) >= 1


def test_one_prefix_guessed_again_and_again_is_refused_unlooked(api: Api, alice: Account) -> None:
    c = api.client
    limit = c.app.state.settings.auth_failures_per_minute
    same = {"Authorization": "Bearer mf_samepfx-" + "x" * 30}
    codes = [c.get(f"{API}/subjects", headers=same).status_code for _ in range(limit + 3)]
    assert codes[:limit] == [401] * limit and set(codes[limit:]) == {429}
    assert c.get(f"{API}/subjects", headers=alice.headers).status_code == 200
    # No token is no guess: not counted, never 429.
    assert c.get(f"{API}/subjects").status_code == 401


@contextmanager
def _served(app: FastAPI, forwarded_allow_ips: str) -> Iterator[str]:
    """`app` on a real uvicorn at 127.0.0.1, with serve's proxy options."""
    port = free_port()
    config = uvicorn.Config(
        app, host="127.0.0.1", port=port, log_level="warning", **proxy_options(forwarded_allow_ips)
    )
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}{API}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def _rotating_forwarded(base: str, count: int) -> list[int]:
    with httpx.Client(base_url=base, timeout=10) as http:
        return [
            http.get(
                "/subjects", headers={**_wrong(), "X-Forwarded-For": f"203.0.113.{i % 250 + 1}"}
            ).status_code
            for i in range(count)
        ]


def test_a_rotating_forwarded_header_from_localhost_is_not_believed(
    settings: Settings, store: LocalArtifactStore, database_url: str
) -> None:
    limit = settings.auth_failures_per_minute
    app = create_app(settings, store=store, dispatcher=RecordingDispatcher())
    valid = _fresh_token(database_url)
    with _served(app, "") as base:  # serve's default: no proxy trusted
        codes = _rotating_forwarded(base, limit + 20)
        assert codes[:limit] == [401] * limit and set(codes[limit:]) == {429}
        assert httpx.get(f"{base}/subjects", headers=valid, timeout=10).status_code == 200


def test_a_configured_proxy_has_its_clients_counted_apart(
    settings: Settings, store: LocalArtifactStore
) -> None:
    limit = settings.auth_failures_per_minute
    app = create_app(settings, store=store, dispatcher=RecordingDispatcher())
    with _served(app, "127.0.0.1") as base:
        # Each forwarded address fails once (250 of them): none reaches the limit.
        assert set(_rotating_forwarded(base, limit + 20)) == {401}
