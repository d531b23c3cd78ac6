"""Safe to expose: security headers everywhere, no-store on API answers, a full Allow on
405, a limit on failed authentication, models that are not installed refused at once, and
no server paths in what users see."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.db import capture
from services.db.engine import session_scope
from services.db.enums import UploadKind
from services.db.tables import Trial
from services.path_redaction import redact_paths, redact_tree
from services.settings import Settings
from tests.services.api.factory import API, Account, Api


def test_security_headers_on_every_kind_of_answer(api: Api, alice: Account) -> None:
    c = api.client
    answers = [
        c.get(f"{API}/health"),
        c.get(f"{API}/subjects", headers=alice.headers),
        c.get(f"{API}/nope"),
        c.post(
            f"{API}/subjects",
            content=b'{"name":"\\ud800"}',
            headers={**alice.headers, "Content-Type": "application/json"},
        ),
        c.get("/docs"),
        c.get("/"),
    ]
    for response in answers:
        assert response.headers["x-content-type-options"] == "nosniff", response.url
        assert response.headers["referrer-policy"] == "no-referrer"
        assert "frame-ancestors 'none'" in response.headers["content-security-policy"]
    for response in answers[:4]:
        assert response.headers["cache-control"] == "no-store"
    issued = c.post(f"{API}/auth/tokens", json={"name": "laptop"}, headers=alice.headers)
    assert issued.status_code == 201 and issued.headers["cache-control"] == "no-store"


def test_docs_are_served_from_our_own_assets(api: Api) -> None:
    for page, script in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
        response = api.client.get(page)
        assert response.status_code == 200, response.text
        assert "cdn" not in response.text.lower() and "https://" not in response.text
        assert f"/assets/vendor/{script.split('-')[0].split('.')[0]}" in response.text
        csp = response.headers["content-security-policy"]
        assert "script-src 'self'" in csp and "unsafe-eval" not in csp
        src = next(line.split('"')[1] for line in response.text.splitlines() if script in line)
        asset = api.client.get(src)
        assert asset.status_code == 200 and len(asset.content) > 100_000


def test_405_lists_every_method_of_the_path(api: Api, alice: Account) -> None:
    response = api.client.put(f"{API}/subjects/1", headers=alice.headers)
    assert response.status_code == 405
    assert set(response.headers["allow"].split(", ")) == {"GET", "PATCH", "DELETE"}


def test_failed_authentication_is_rate_limited(api: Api, alice: Account) -> None:
    c = api.client
    limit = c.app.state.settings.auth_failures_per_minute
    codes = [
        c.get(f"{API}/subjects", headers={"Authorization": "Bearer mf_wrong"}).status_code
        for _ in range(limit)
    ]
    assert set(codes) == {401}
    blocked = c.get(f"{API}/subjects", headers={"Authorization": "Bearer mf_wrong"})
    assert blocked.status_code == 429 and int(blocked.headers["retry-after"]) >= 1
    # Only the wrong tokens: a valid one from the same address still gets in.
    assert c.get(f"{API}/subjects", headers=alice.headers).status_code == 200


def _video_trial(api: Api, who: Account, database_url: str) -> int:
    session = api.session(who)
    trial_id = api.uploaded_trial(who, session["id"])
    with session_scope(database_url) as db:
        for upload in capture.list_uploads(db, trial_id=trial_id):
            upload.kind = UploadKind.VIDEO
        db.get_one(Trial, trial_id)
    return trial_id


def test_models_not_installed_are_refused_with_the_fetch_command(
    api: Api, alice: Account, database_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trial_id = _video_trial(api, alice, database_url)
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path / "no-models"))
    url = f"{API}/trials/{trial_id}/process"
    enhancer = api.client.post(
        url, json={"enhancer": {"model": "opencap-v0.3"}}, headers=alice.headers
    )
    assert enhancer.status_code == 422, enhancer.text
    assert "markerflow models fetch" in enhancer.json()["detail"]["message"]
    # markerflow-lstm's weights are committed, so only the pose model is missing here
    only_pose = {"pose": {"model": "auto"}, "enhancer": {"model": "markerflow-lstm"}}
    pose = api.client.post(url, json=only_pose, headers=alice.headers)
    assert pose.status_code == 422, pose.text
    detail = pose.json()["detail"]
    assert detail["field"] == "pose.model" and "markerflow models add-pose" in detail["message"]
    assert str(tmp_path) not in pose.text
    stub = api.client.post(
        url, json={**only_pose, "pose": {"model": "stub"}}, headers=alice.headers
    )
    assert stub.status_code == 202, stub.text


def test_server_paths_are_redacted(tmp_path: Path) -> None:
    settings = Settings(
        environment="test", secret_key="test-signing-key-x20-abcdef", data_dir=tmp_path / "d"
    )
    message = f"{settings.artifacts_dir}/sessions/1/a.npz is missing; see /usr/lib/x/y.py"
    shown = redact_paths(message, settings)
    assert str(tmp_path) not in shown and "/usr/lib" not in shown
    assert shown == "<artifacts>/sessions/1/a.npz is missing; see y.py"
    report = redact_tree({"steps": [{"model": f"{tmp_path}/d/models/m.onnx"}]}, settings)
    assert report == {"steps": [{"model": "<data>/models/m.onnx"}]}
