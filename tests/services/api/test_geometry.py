"""GET /geometry/{name}.glb: the installed bone meshes, public and cacheable, from our origin.
No database is touched, so the app is made here, not by the per-backend `client` fixture."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from models.registry import load_registry, sha256_of
from services.api.app import create_app
from services.settings import Settings


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(
        environment="test",
        data_dir=tmp_path / "data",
        database_url=f"sqlite:///{tmp_path / 'unused.db'}",
        artifacts_dir=tmp_path / "store",
        secret_key="test-secret-not-default",
    )
    with TestClient(create_app(settings)) as c:
        yield c


def test_an_installed_mesh_is_served_without_auth(client: TestClient) -> None:
    entry = load_registry().get("opensim-geometry", kind="geometry")
    glb = next(f for f in entry.converted if f.path == "femur_r.glb")
    response = client.get("/geometry/femur_r.glb")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "model/gltf-binary"
    assert response.headers["cache-control"].startswith("public")
    assert response.content[:4] == b"glTF"
    assert sha256_of(entry.directory() / glb.path) == glb.sha256
    assert len(response.content) == (entry.directory() / glb.path).stat().st_size
    assert response.headers["etag"] == f'"{glb.sha256}"'
    again = client.get("/geometry/femur_r.glb", headers={"If-None-Match": response.headers["etag"]})
    assert again.status_code == 304 and not again.content


def test_unknown_or_uninstalled_meshes_are_404(
    client: TestClient, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for path in ("/geometry/no_such_bone.glb", "/geometry/..%2Fmanifest.glb", "/geometry/femur_r"):
        response = client.get(path)
        assert response.status_code == 404, path
        assert response.headers["content-type"].startswith("application/json"), path
    monkeypatch.setenv("MARKERFLOW_MODELS_DIR", str(tmp_path / "empty"))
    response = client.get("/geometry/femur_r.glb")
    assert response.status_code == 404 and "models fetch" in response.json()["detail"]["message"]


def test_the_route_is_in_the_openapi_spec(client: TestClient) -> None:
    spec = client.get("/api/v1/openapi.json").json()
    op = spec["paths"]["/geometry/{name}.glb"]["get"]
    assert "model/gltf-binary" in op["responses"]["200"]["content"]
    assert "security" not in op
