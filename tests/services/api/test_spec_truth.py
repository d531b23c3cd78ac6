"""The spec tells the truth (issue 27, item 8): what the server refuses, the OpenAPI spec
refuses too, and what the spec allows, the server takes. Each case is one that schemathesis
found the two disagreeing on."""

from __future__ import annotations

import re
from typing import Any

import pytest
from pydantic import ValidationError

from pipeline.camera import DIST_COUNTS
from services.api.input_policy import ECHO_CHARS
from services.api.schemas.runs import RunOverrides
from tests.services.api.factory import API, Account, Api, calibration_doc


def _resolve(spec: dict[str, Any], schema: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in schema:
        schema = spec["components"]["schemas"][schema["$ref"].rsplit("/", 1)[-1]]
    return schema


def _strings(spec: dict[str, Any], schema: Any, path: str, seen: set[str]) -> list[tuple]:
    """(path, schema) of every string schema reachable from `schema`."""
    if isinstance(schema, dict) and "$ref" in schema:
        name = schema["$ref"]
        if name in seen:
            return []
        seen = {*seen, name}
        schema = _resolve(spec, schema)
    found: list[tuple] = []
    if isinstance(schema, dict):
        if schema.get("type") == "string":
            found.append((path, schema))
        for key, value in schema.items():
            if isinstance(value, dict | list):
                found += _strings(spec, value, f"{path}/{key}", seen)
    elif isinstance(schema, list):
        for i, value in enumerate(schema):
            found += _strings(spec, value, f"{path}/{i}", seen)
    return found


def _request_strings(spec: dict[str, Any]) -> list[tuple]:
    found: list[tuple] = []
    for route, operations in spec["paths"].items():
        for method, op in operations.items():
            where = f"{method.upper()} {route}"
            for p in op.get("parameters", []):
                found += _strings(spec, p["schema"], f"{where} {p['in']} {p['name']}", set())
            body = op.get("requestBody", {}).get("content", {}).get("application/json")
            if body is not None:
                found += _strings(spec, body["schema"], f"{where} body", set())
    return found


def test_every_request_string_in_the_spec_excludes_nul(api: Api) -> None:
    spec = api.client.app.openapi()  # type: ignore[attr-defined]
    strings = _request_strings(spec)
    assert len(strings) > 20
    free = [(where, s) for where, s in strings if not {"enum", "const", "format"} & s.keys()]
    assert [where for where, s in free if "pattern" not in s] == []
    for where, schema in free:
        pattern = re.compile(schema["pattern"])
        assert pattern.search("a\x00b") is None, where
    names = [s for where, s in free if where == f"POST {API}/auth/tokens body/properties/name"]
    assert names and names[0]["minLength"] == 1


def test_nul_and_blank_names_are_refused_as_the_spec_says(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    for name in ("", "   ", "\x1f", "a\x00b"):
        refused = c.post(f"{API}/auth/tokens", json={"name": name}, headers=h)
        assert refused.status_code == 422, (name, refused.text)
    made = api.ok(c.post(f"{API}/auth/tokens", json={"name": " laptop "}, headers=h), 201)
    assert made["name"] == "laptop"
    nul_query = c.get(f"{API}/runs/1/keypoints-2d", params={"camera": "a\x00"}, headers=h)
    assert nul_query.status_code == 422


def test_null_overrides_take_the_default() -> None:
    smoothing = {"static_window": {"smoothing_cutoff_hz": None}}
    doc = {"enhancer": None, "filter": {"order": None}, "scaling": smoothing}
    # The smoothing cutoff takes null itself (no smoothing); the others take their default.
    assert RunOverrides.model_validate(doc).model_dump(exclude_unset=True) == {
        "filter": {},
        "scaling": smoothing,
    }
    with pytest.raises(ValidationError, match="enhancer is now enhancer.model"):
        RunOverrides.model_validate({"enhancer": "x"})
    assert RunOverrides.model_validate({"filter": {"order": 4.0}}).filter.order == 4
    with pytest.raises(ValidationError):
        RunOverrides.model_validate({"filter": {"order": True}})


def test_batch_settings_take_a_null_enhancer(api: Api, alice: Account) -> None:
    body = {"filter": {"trial_ids": [2**31 - 1]}, "settings": {"enhancer": None}}
    missing = api.client.post(f"{API}/batches", json=body, headers=alice.headers)
    # Past validation (no "flat name"): the unknown trial is what is wrong.
    assert missing.status_code == 404, missing.text
    assert missing.json()["detail"]["field"] == "filter.trial_ids"


def test_calibration_integers_and_distortion_counts(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    subject = api.subject(alice)
    doc = calibration_doc()
    doc["cameras"][0]["image_size"] = [64.0, 48.0]  # an integer, as JSON Schema counts them
    made = c.post(
        f"{API}/sessions", json={"subject_id": subject["id"], "calibration": doc}, headers=h
    )
    assert made.status_code == 201, made.text
    assert made.json()["calibration"]["cameras"][0]["image_size"] == [64, 48]
    for bad in ([64.5, 48], ["64", 48], [True, 48]):
        doc["cameras"][0]["image_size"] = bad
        body = {"subject_id": subject["id"], "calibration": doc}
        assert c.post(f"{API}/sessions", json=body, headers=h).status_code == 422, bad
    doc["cameras"][0]["image_size"] = [64, 48]
    doc["cameras"][0]["dist"] = [0.0] * 10
    body = {"subject_id": subject["id"], "calibration": doc}
    assert c.post(f"{API}/sessions", json=body, headers=h).status_code == 422
    spec = c.app.openapi()  # type: ignore[attr-defined]
    dist = spec["components"]["schemas"]["CameraDoc"]["properties"]["dist"]
    assert sorted(branch["minItems"] for branch in dist["anyOf"]) == list(DIST_COUNTS)
    assert all(branch["minItems"] == branch["maxItems"] for branch in dist["anyOf"])
    as_text = c.post(f"{API}/sessions", json={"subject_id": str(subject["id"])}, headers=h)
    assert as_text.status_code == 422


def test_booleans_are_strict_and_emails_have_no_space(api: Api) -> None:
    admin = api.account(admin=True)
    c, h = api.client, admin.headers
    for body in (
        {"email": "zero@example.org", "is_admin": 0},
        {"email": "sp ace@example.org"},
        {"email": "no-domain@x"},
    ):
        assert c.post(f"{API}/users", json=body, headers=h).status_code == 422, body
    made = api.ok(c.post(f"{API}/users", json={"email": "Ok@Example.org"}, headers=h), 201)
    assert made["email"] == "ok@example.org"


def test_the_spec_states_the_echo_length(api: Api) -> None:
    description = api.client.app.openapi()["info"]["description"]  # type: ignore[attr-defined]
    assert f"at most {ECHO_CHARS} characters" in description
