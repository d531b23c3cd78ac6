from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from services.api.app import create_app
from services.db import accounts
from services.db.engine import session_scope
from services.settings import Settings
from tests.services.api.factory import API, Account, Api


def test_health_and_root_need_no_token(client: TestClient) -> None:
    health = client.get(f"{API}/health")
    assert health.status_code == 200 and health.json()["status"] == "ok"
    root = client.get("/", follow_redirects=False)
    assert root.status_code in (200, 503)  # the dashboard, or "run make setup" if not built
    assert client.get(f"{API}/openapi.json").json()["paths"][f"{API}/health"]


def test_missing_malformed_and_unknown_tokens_answer_401(client: TestClient) -> None:
    for headers in (
        {},
        {"Authorization": "Basic dXNlcjpwYXNz"},
        {"Authorization": "Bearer"},
        {"Authorization": "Bearer mf_not-a-real-token"},
        {"Authorization": "Bearer " + "x" * 500},
    ):
        response = client.get(f"{API}/users/me", headers=headers)
        assert response.status_code == 401, headers
        assert response.headers["www-authenticate"] == "Bearer"
        assert response.json()["detail"]["field"] == "authorization"


def test_me_and_revoked_token(api: Api, alice: Account, database_url: str) -> None:
    me = api.ok(api.client.get(f"{API}/users/me", headers=alice.headers))
    assert me["id"] == alice.id and me["is_admin"] is False

    second = api.ok(
        api.client.post(f"{API}/auth/tokens", json={"name": "laptop"}, headers=alice.headers), 201
    )
    assert second["token"].startswith("mf_")
    laptop = {"Authorization": f"Bearer {second['token']}"}
    assert api.client.get(f"{API}/users/me", headers=laptop).status_code == 200
    listed = api.ok(api.client.get(f"{API}/auth/tokens", headers=alice.headers))
    assert listed["count"] == 2 and all("token" not in t for t in listed["data"])

    revoked = api.client.delete(f"{API}/auth/tokens/{second['id']}", headers=alice.headers)
    assert revoked.status_code == 204
    after = api.client.get(f"{API}/users/me", headers=laptop)
    assert after.status_code == 401 and after.headers["www-authenticate"] == "Bearer"
    with session_scope(database_url) as db:  # revoked straight in the data layer too
        accounts.revoke_token(db, user_id=alice.id, token_id=listed["data"][0]["id"])
    assert api.client.get(f"{API}/users/me", headers=alice.headers).status_code == 401


def test_tokens_of_others_cannot_be_revoked(api: Api, alice: Account, bob: Account) -> None:
    bobs = api.ok(api.client.get(f"{API}/auth/tokens", headers=bob.headers))["data"][0]
    response = api.client.delete(f"{API}/auth/tokens/{bobs['id']}", headers=alice.headers)
    assert response.status_code == 404
    assert api.client.get(f"{API}/users/me", headers=bob.headers).status_code == 200


def test_only_admins_list_and_create_users(api: Api, alice: Account) -> None:
    admin = api.account(admin=True)
    assert api.client.get(f"{API}/users", headers=alice.headers).status_code == 403
    created = api.ok(
        api.client.post(f"{API}/users", json={"email": "New@Example.org"}, headers=admin.headers),
        201,
    )
    assert created["email"] == "new@example.org" and created["token"]["token"].startswith("mf_")
    fresh = {"Authorization": f"Bearer {created['token']['token']}"}
    assert api.ok(api.client.get(f"{API}/users/me", headers=fresh))["id"] == created["id"]
    again = api.client.post(
        f"{API}/users", json={"email": "new@example.org"}, headers=admin.headers
    )
    assert again.status_code == 409 and again.json()["detail"]["field"] == "email"
    bad = api.client.post(f"{API}/users", json={"email": "nope"}, headers=admin.headers)
    # The spec's pattern refuses it (FastAPI's list names the field).
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "email"]
    listed = api.ok(api.client.get(f"{API}/users?limit=500", headers=admin.headers))
    assert {alice.id, admin.id, created["id"]} <= {u["id"] for u in listed["data"]}
    assert (
        api.client.post(
            f"{API}/users", json={"email": "x@y.org"}, headers=alice.headers
        ).status_code
        == 403
    )


def test_unknown_routes_use_the_error_shape(client: TestClient) -> None:
    response = client.get(f"{API}/nope")
    assert response.status_code == 404
    assert response.json() == {"detail": {"field": None, "message": "Not Found"}}


def test_create_app_touches_no_database(tmp_path: Path) -> None:
    db_file = tmp_path / "data" / "app.db"
    settings = Settings(
        environment="test",
        data_dir=tmp_path / "data",
        database_url=f"sqlite:///{db_file}",
        secret_key="test-secret-not-default",
    )
    app = create_app(settings)
    assert not (tmp_path / "data").exists()
    with TestClient(app) as client:  # the lifespan only makes the directories
        assert (tmp_path / "data").is_dir() and not db_file.exists()
        assert client.get(f"{API}/health").status_code == 200
        assert client.get("/docs").status_code == 200
        spec = client.get(f"{API}/openapi.json").json()
        upload = spec["paths"][f"{API}/trials/{{trial_id}}/uploads/{{camera}}"]["put"]
        assert (
            "file"
            in upload["requestBody"]["content"]["multipart/form-data"]["schema"]["properties"]
        )
        assert not db_file.exists()
