"""The input policy at the edge: every hand-made hostile request answers its 4xx, never a
500, nothing is written before a failure, and errors repeat little of what they refuse."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import pytest
from fastapi import status
from fastapi.testclient import TestClient
from sqlalchemy.exc import DataError as SQLDataError

from benchmarks.hostile_inputs import Ids, cases, multipart, request_args
from services.api.app import create_app
from services.api.errors import ApiError, cut_echoes
from services.api.input_policy import ECHO_CHARS
from services.api.responses import commit_response
from services.api.schemas.sessions import SessionPublic
from services.api.security_headers import ALWAYS, API_CSP
from services.db import capture
from services.db.engine import session_scope
from services.db.tables import CaptureSession
from services.queue_contract import RecordingDispatcher
from services.settings import Settings
from services.storage import LocalArtifactStore
from tests.services.api.conftest import MAX_UPLOAD_BYTES
from tests.services.api.factory import API, Account, Api, calibration_doc, keypoints_npz_bytes


def _ids(api: Api, who: Account) -> Ids:
    session = api.session(who)
    trial = api.uploaded_trial(who, session["id"])
    return Ids(session["subject_id"], session["id"], trial, calibration_doc())


def test_every_hostile_case_gets_its_4xx(api: Api, alice: Account) -> None:
    ids = _ids(api, alice)
    corpus = cases(ids)
    assert len(corpus) >= 25
    wrong = []
    for case in corpus:
        response = api.client.request(case.method, case.path, **request_args(case, alice.token))
        if response.status_code not in case.expected:
            wrong.append((case.name, response.status_code, response.text[:200]))
        # Bounded echo: no error repeats a large input back.
        assert len(response.content) < 4096, case.name
    assert wrong == []


def test_refusals_name_the_field(api: Api, alice: Account) -> None:
    c, h = api.client, {**alice.headers, "Content-Type": "application/json"}
    body = b'{"name":"S","height_m":1.7,"mass_kg":60,"notes":"x\\ud800"}'
    detail = c.post(f"{API}/subjects", content=body, headers=h).json()["detail"]
    assert detail["field"] == "notes" and "surrogate" in detail["message"]
    ids = _ids(api, alice)
    calibration = calibration_doc()
    doc = {"subject_id": ids.subject_id, "calibration": calibration}
    text = json.dumps(doc).replace('"cam1"', '"cam\\u0000"')
    detail = c.post(f"{API}/sessions", content=text.encode(), headers=h).json()["detail"]
    assert detail["field"] == "calibration.cameras.1.name" and "NUL" in detail["message"]
    nan = c.post(
        f"{API}/trials/{ids.trial_id}/process", content=b'{"filter":{"cutoff_hz":NaN}}', headers=h
    )
    assert nan.json()["detail"]["field"] == "filter.cutoff_hz"


def test_a_surrogate_in_a_calibration_leaves_every_read_working(api: Api, alice: Account) -> None:
    c, h = api.client, alice.headers
    before = api.ok(c.get(f"{API}/sessions", headers=h))["count"]
    ids = _ids(api, alice)
    body = (
        b'{"subject_id": %d, "calibration": {"format": "markerflow-calibration", "version": 1,'
        b' "cameras": [{"name": "\\ud800"}]}}' % ids.subject_id
    )
    refused = c.post(
        f"{API}/sessions", content=body, headers={**h, "Content-Type": "application/json"}
    )
    assert refused.status_code == 422
    listing = api.ok(c.get(f"{API}/sessions", headers=h))
    assert listing["count"] == before + 1  # only the session _ids made
    assert api.ok(c.get(f"{API}/sessions/{ids.session_id}", headers=h))["id"] == ids.session_id


def test_a_row_whose_response_cannot_encode_is_never_committed(
    api: Api, alice: Account, database_url: str
) -> None:
    """The second line of defence, on the issue's reproducer: a calibration holding a lone
    surrogate (stored fine as escaped JSON, never encodable back) that got past the policy
    is rolled back, not committed."""
    subject_id = api.subject(alice)["id"]
    bad = calibration_doc(("cam\ud800", "cam1"))
    # SQLite stores the escaped surrogate (and only the encoding check can catch it);
    # PostgreSQL's JSONB refuses it at the flush. Either way the request fails whole.
    with pytest.raises((ApiError, SQLDataError)) as refused, session_scope(database_url) as db:
        session = capture.create_session(
            db, owner_id=alice.id, subject_id=subject_id, calibration=bad
        )
        commit_response(db, SessionPublic, session, status.HTTP_201_CREATED)
    if isinstance(refused.value, ApiError):
        assert refused.value.status_code == 422
    with session_scope(database_url) as db:
        assert db.query(CaptureSession).filter_by(owner_id=alice.id).count() == 0
    assert api.ok(api.client.get(f"{API}/sessions", headers=alice.headers))["count"] == 0


def test_limits_are_in_the_openapi_spec(api: Api) -> None:
    spec = api.client.get(f"{API}/openapi.json").json()
    schemas = spec["components"]["schemas"]
    height = schemas["SubjectCreate"]["properties"]["height_m"]
    # optional since the height may be estimated: a number in range, or null
    number = next(s for s in height.get("anyOf", [height]) if s.get("type") == "number")
    assert (number["minimum"], number["maximum"]) == (0.5, 2.5)
    assert "pattern" in schemas["CameraDoc"]["properties"]["name"]
    assert "1048576 bytes" in spec["info"]["description"]
    post = spec["paths"][f"{API}/subjects"]["post"]["responses"]
    assert {"413", "422", "429"} <= set(post)
    assert "ErrorBody" in str(post["422"]) and "ValidationBody" in str(post["422"])


def test_repeating_one_form_field_hits_the_part_limit(api: Api, alice: Account) -> None:
    ids = _ids(api, alice)
    body, content_type = multipart(40)
    response = api.client.put(
        f"{API}/trials/{ids.trial_id}/uploads/cam0",
        content=body,
        headers={**alice.headers, "Content-Type": content_type},
    )
    assert response.status_code == 422 and "parts" in response.json()["detail"]["message"]


@pytest.mark.parametrize("count", [4, 5, 8, 12, 14])
def test_a_calibration_takes_every_distortion_count_opencv_takes(
    api: Api, alice: Account, count: int
) -> None:
    """Pose2Sim writes 4 coefficients; OpenCV (and pipeline.camera) take 4, 5, 8, 12 or 14."""
    calibration = calibration_doc()
    for cam in calibration["cameras"]:
        cam["dist"] = [0.0] * count
    created = api.session(alice, calibration=calibration)
    assert len(created["calibration"]["cameras"][0]["dist"]) == count


def test_a_calibration_with_six_distortion_coefficients_is_refused(
    api: Api, alice: Account
) -> None:
    calibration = calibration_doc()
    calibration["cameras"][0]["dist"] = [0.0] * 6
    subject = api.subject(alice)
    response = api.client.post(
        f"{API}/sessions",
        json={"subject_id": subject["id"], "calibration": calibration},
        headers=alice.headers,
    )
    assert response.status_code == 422
    assert "4, 5, 8, 12, 14" in response.text and "got 6" in response.text


# --- issue 27: one policy for every body, 4xx for every parse error, short echoes ---------


def _chunks(head: bytes, total: int) -> Iterator[bytes]:
    """A body with no Content-Length (sent chunked): only counting can refuse it."""
    yield head
    for _ in range(total // 65536):
        yield b"a" * 65536


@pytest.mark.parametrize(
    "content_type",
    [
        "application/json",
        "application/json\xa0",
        "text/plain",
        "application/octet-stream",
        'x/y;;="',
        "multipart/form-data; boundary=b",
    ],
)
def test_a_body_of_any_type_without_a_length_is_refused_before_authentication(
    api: Api, alice: Account, content_type: str
) -> None:
    for headers in ({}, alice.headers):
        response = api.client.post(
            f"{API}/subjects",
            content=_chunks(b'{"name": "', 3 * 1024 * 1024),
            headers={**headers, "Content-Type": content_type.encode("latin-1")},
        )
        assert response.status_code == 413, (content_type, response.text[:200])
        assert "1048576-byte limit" in response.json()["detail"]["message"]
        assert response.headers["cache-control"] == "no-store"


def test_uploads_keep_their_own_limit(
    settings: Settings,
    store: LocalArtifactStore,
    dispatcher: RecordingDispatcher,
    database_url: str,
) -> None:
    """The upload route streams its multipart body under the upload limit, not the body limit
    every other route has: an NPZ bigger than the body limit is still accepted there."""
    small = settings.model_copy(update={"max_json_bytes": 4096})
    with TestClient(create_app(small, store=store, dispatcher=dispatcher)) as client:
        api = Api(client, database_url)
        who = api.account()
        trial_id = api.trial(who, api.session(who)["id"])["id"]
        npz = keypoints_npz_bytes(frames=40)
        assert 4096 < len(npz) < MAX_UPLOAD_BYTES
        stored = api.upload(who, trial_id, "cam0", npz, filename="cam0.npz")
        assert stored.status_code == 201, stored.text[:300]
        refused = client.post(
            f"{API}/subjects",
            content=b"x" * 5000,
            headers={**who.headers, "Content-Type": "text/plain"},
        )
        assert refused.status_code == 413


def test_an_unhandled_exception_answers_500_with_the_security_headers(
    settings: Settings, store: LocalArtifactStore
) -> None:
    app = create_app(settings, store=store)

    def boom() -> None:
        raise RuntimeError("a bug, with a secret path /srv/data in its message")

    app.add_api_route(f"{API}/boom", boom, methods=["GET"])
    with TestClient(app, raise_server_exceptions=False) as client:
        response = client.get(f"{API}/boom")
    assert response.status_code == 500
    for name, value in ALWAYS.items():
        assert response.headers[name] == value
    assert response.headers["cache-control"] == "no-store"
    assert response.headers["content-security-policy"] == API_CSP
    assert "secret" not in response.text
    assert response.json()["detail"]["field"] is None


def _longest_run(text: str, char: str) -> int:
    return max((len(m) for m in re.findall(f"{re.escape(char)}+", text)), default=0)


def test_errors_echo_at_most_the_documented_characters(api: Api, alice: Account) -> None:
    """Every place a refusal may quote the request: a validation error's `input` and `loc`,
    the policy's field path, an app message quoting a value, a query value."""
    c, h = api.client, {**alice.headers, "Content-Type": "application/json"}
    ids = _ids(api, alice)
    good = {"name": "S", "height_m": 1.7, "mass_kg": 60}
    upload, file = API + f"/trials/{ids.trial_id}/uploads/{{}}", {"file": ("a.mp4", b"xx")}
    process = f"{API}/trials/{ids.trial_id}/process"
    admin, email = api.account(admin=True), {"email": "q" * 300 + "@x.org"}
    api.ok(c.post(f"{API}/users", json=email, headers=admin.headers), 201)
    sent = [
        c.post(f"{API}/subjects", json={**good, "name": "q" * 456}, headers=h),
        c.post(f"{API}/subjects", content=b'{"' + b"q" * 456 + b'": {"a": "\\ud800"}}', headers=h),
        c.post(f"{API}/subjects", content=b'{"' + b"q" * 456 + b'": NaN}', headers=h),
        c.post(f"{API}/subjects", json={**good, "height_m": 10**39}, headers=h),
        c.post(f"{API}/subjects", content=b'{"name": ' + b"9" * 456 + b"}", headers=h),
        c.get(f"{API}/sessions", params={"created_before": "q" * 456}, headers=h),
        c.post(process, json={"enhancer": {"model": "q" * 456}}, headers=h),
        c.post(process, json={"q" * 456: 1}, headers=h),
        c.post(process, json={"filter": {"q" * 456: 1}}, headers=h),
        c.post(f"{API}/auth/tokens", json={"name": "q" * 456}, headers=h),
        # App messages quoting a value: an unknown camera, a bad form field, a taken email.
        c.put(upload.format("q" * 60), files=file, headers=alice.headers),
        c.put(upload.format("cam0"), files=file, data={"kind": "q" * 500}, headers=alice.headers),
        c.post(f"{API}/users", json=email, headers=admin.headers),
    ]
    for response in sent:
        assert 400 <= response.status_code < 500, response.text[:300]
        assert _longest_run(response.text, "q") <= ECHO_CHARS, response.text[:600]
        assert _longest_run(response.text, "9") <= ECHO_CHARS, response.text[:600]
    assert "456 digits" in sent[4].json()["detail"]["message"]


def test_cut_echoes_keeps_the_apps_words_and_cuts_quoted_input() -> None:
    message = f"unknown pose model {'x y ' * 30!r}; use 'auto' or 'stub'; {'e' * 300}@a.b taken"
    cut = cut_echoes(message)
    assert "use 'auto' or 'stub'" in cut and cut.startswith("unknown pose model '")
    assert _longest_run(cut, "e") == ECHO_CHARS and "x y " * 11 not in cut
    for kept in (
        "camera 'cam0': field 'K' must be 3x3",
        "triangulation.views.left_right.min_gain_px must be above 0",
    ):
        assert cut_echoes(kept) == kept
