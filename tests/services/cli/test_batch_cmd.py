"""`markerflow batch reprocess` / `show` against a fake API (httpx.MockTransport)."""

from __future__ import annotations

import json
from typing import Any

import httpx
import pytest
from typer.testing import CliRunner

from services import client as client_module
from services.cli.batch_cmd import batch_app, build_request

BATCH = {
    "id": 7,
    "owner_id": 1,
    "filter": {"session_ids": [3]},
    "settings": {"filter": {"cutoff_hz": 6.0}},
    "created_at": "2026-01-01T00:00:00Z",
    "run_count": 2,
    "counts": {"queued": 2, "running": 0, "done": 0, "failed": 0},
}


@pytest.fixture
def fake_api(monkeypatch: pytest.MonkeyPatch) -> list[httpx.Request]:
    seen: list[httpx.Request] = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        if request.headers.get("authorization") != "Bearer mf_good":
            return httpx.Response(401, json={"detail": {"field": None, "message": "bad token"}})
        if request.method == "POST" and request.url.path == "/api/v1/batches":
            body = json.loads(request.content)
            if body["filter"].get("session_ids") == [99]:
                detail = {"field": "filter.session_ids", "message": "session 99 not found"}
                return httpx.Response(404, json={"detail": detail})
            skipped = [{"trial_id": 5, "reason": "no upload for cam1"}]
            return httpx.Response(201, json={**BATCH, "skipped": skipped})
        if request.url.path == "/api/v1/batches/7":
            return httpx.Response(200, json={**BATCH, "counts": {**BATCH["counts"], "done": 2}})
        return httpx.Response(404, json={"detail": {"field": None, "message": "Not Found"}})

    real = client_module.Client

    def make(*args: Any, **kwargs: Any) -> client_module.Client:
        return real(*args, transport=httpx.MockTransport(handler), **kwargs)

    monkeypatch.setattr(client_module, "Client", make)
    return seen


def test_reprocess_posts_the_filter_and_prints_the_batch(fake_api: list[httpx.Request]) -> None:
    args = ["reprocess", "--session", "3", "--trial", "4", "--trial", "5", "--since", "2026-01-01"]
    args += ["--enhancer-was", "lstm", "--cutoff-hz", "6", "--token", "mf_good"]
    result = CliRunner().invoke(batch_app, [*args, "--url", "http://api.test"])
    assert result.exit_code == 0, result.output
    assert "batch 7: 2 run(s): queued 2" in result.output
    assert "skipped trial 5: no upload for cam1" in result.output
    body = json.loads(fake_api[0].content)
    assert body == {
        "filter": {
            "session_ids": [3],
            "trial_ids": [4, 5],
            "created_after": "2026-01-01T00:00:00+00:00",
            "enhancer": "lstm",
        },
        "settings": {"filter": {"cutoff_hz": 6.0}},
        "all_users": False,
    }


def test_show_prints_counts(fake_api: list[httpx.Request]) -> None:
    result = CliRunner().invoke(batch_app, ["show", "7", "--token", "mf_good", "--url", "http://x"])
    assert result.exit_code == 0, result.output
    assert "batch 7: 2 run(s): queued 2, done 2" in result.output


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["reprocess", "--session", "99", "--token", "mf_good"], "(filter.session_ids)"),
        (["reprocess", "--session", "3", "--token", "mf_bad"], "HTTP 401: bad token"),
        (["show", "8", "--token", "mf_good"], "HTTP 404"),
    ],
)
def test_api_errors_are_one_line(fake_api: list[httpx.Request], args: list[str], message: str):
    result = CliRunner().invoke(batch_app, [*args, "--url", "http://x"])
    assert result.exit_code == 1
    assert message in result.output and "Traceback" not in result.output


def test_a_filter_is_required_and_dates_are_checked() -> None:
    runner = CliRunner()
    none = runner.invoke(batch_app, ["reprocess", "--cutoff-hz", "6", "--token", "mf_good"])
    assert none.exit_code == 2 and "at least one" in none.output
    bad = runner.invoke(batch_app, ["reprocess", "--since", "yesterday", "--token", "t"])
    assert bad.exit_code == 2 and "ISO date" in bad.output
    flt, _ = build_request(
        sessions=None,
        trials=None,
        since=None,
        until="2026-02-01T10:00:00+02:00",
        enhancer_was=None,
        enhancer="v2",
        cutoff_hz=None,
    )
    assert flt == {"created_before": "2026-02-01T10:00:00+02:00"}


def test_unreachable_server_is_a_clear_error() -> None:
    result = CliRunner().invoke(
        batch_app, ["show", "1", "--token", "mf_good", "--url", "http://127.0.0.1:9"]
    )
    assert result.exit_code == 1 and "cannot reach the API" in result.output
