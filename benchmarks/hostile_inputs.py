"""A corpus of hand-made hostile requests, each with the 4xx it must get.

Shared by tests/services/api/test_input_policy.py (in-process) and `markerflow bench faults`
(over HTTP against `markerflow serve`). Bodies are raw bytes: a client's JSON encoder would
refuse to send a lone surrogate or NaN, which is exactly what an attacker's does not.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from typing import Any

API = "/api/v1"
JSON = {"Content-Type": "application/json"}


@dataclass(frozen=True)
class Ids:
    subject_id: int
    session_id: int
    trial_id: int
    calibration: dict[str, Any]


@dataclass(frozen=True)
class Case:
    name: str
    method: str
    path: str
    expected: frozenset[int]
    body: bytes | None = None
    params: dict[str, str] = field(default_factory=dict)
    headers: dict[str, str] = field(default_factory=dict)
    files: int = 0  # multipart: this many parts named `kind`, then the file


def _raw(doc: Any) -> bytes:
    return json.dumps(doc).encode()


def _nested(depth: int) -> bytes:
    return b'{"a":' * depth + b"1" + b"}" * depth


def _calibration_with(ids: Ids, change: Any) -> bytes:
    doc = copy.deepcopy(ids.calibration)
    change(doc["cameras"][0])
    return _raw({"subject_id": ids.subject_id, "calibration": doc})


def _set(key: str, value: Any) -> Any:
    return lambda cam: cam.__setitem__(key, value)


def cases(ids: Ids) -> list[Case]:
    """Every reproducer from the hardening issue, and their neighbours."""
    subject = f"{API}/subjects"
    sessions = f"{API}/sessions"
    process = f"{API}/trials/{ids.trial_id}/process"
    e422, e413 = frozenset({422}), frozenset({413})
    good = {"name": "S", "height_m": 1.7, "mass_kg": 60}
    surrogate_calibration = json.dumps(
        {"subject_id": ids.subject_id, "calibration": ids.calibration}
    ).replace('"cam0"', '"cam\\ud800"', 1)
    out = [
        Case(
            "surrogate in name",
            "POST",
            subject,
            e422,
            b'{"name":"\\ud800","height_m":1.7,"mass_kg":60}',
        ),
        Case(
            "surrogate in notes", "POST", subject, e422, _raw(good)[:-1] + b',"notes":"a\\udfff"}'
        ),
        Case(
            "surrogate pair is fine",
            "POST",
            subject,
            frozenset({201}),
            _raw(good)[:-1] + b',"notes":"\\ud83d\\ude00"}',
        ),
        Case("surrogate as a key", "POST", subject, e422, _raw(good)[:-1] + b',"\\ud800":1}'),
        Case(
            "NUL in name", "POST", subject, e422, b'{"name":"a\\u0000","height_m":1.7,"mass_kg":60}'
        ),
        Case(
            "invalid UTF-8",
            "POST",
            subject,
            e422,
            b'{"name":"\xff\xfe","height_m":1.7,"mass_kg":60}',
        ),
        Case("surrogate in a calibration", "POST", sessions, e422, surrogate_calibration.encode()),
        Case("NaN cutoff", "POST", process, e422, b'{"filter": {"cutoff_hz": NaN}}'),
        Case("Infinity cutoff", "POST", process, e422, b'{"filter": {"cutoff_hz": Infinity}}'),
        Case("1e400 cutoff", "POST", process, e422, b'{"filter": {"cutoff_hz": 1e400}}'),
        Case(
            "NaN cutoff in a batch",
            "POST",
            f"{API}/batches",
            e422,
            b'{"filter": {"trial_ids": [1]}, "settings": {"filter": {"cutoff_hz": -Infinity}}}',
        ),
        Case(
            "900-deep extra key in a calibration",
            "POST",
            sessions,
            e413,
            _raw({"subject_id": ids.subject_id, "calibration": ids.calibration})[:-2]
            + b', "x": '
            + _nested(900)
            + b"}}",
        ),
        Case("100000-deep body", "POST", subject, e413, b"[" * 100_000 + b"]" * 100_000),
        Case("2 MB notes", "POST", subject, e413, _raw({**good, "notes": "x" * 2_000_000})),
        Case("900 kB name echo", "POST", subject, e422, _raw({**good, "name": "n" * 900_000})),
        Case("bool height", "POST", subject, e422, _raw({**good, "height_m": True})),
        Case("string height", "POST", subject, e422, _raw({**good, "height_m": "1.7"})),
        Case("height 4 m", "POST", subject, e422, _raw({**good, "height_m": 4.0})),
        Case("blank name", "POST", subject, e422, _raw({**good, "name": "   "})),
        Case(
            "boolean camera matrix",
            "POST",
            sessions,
            e422,
            _calibration_with(ids, _set("K", [[True] * 3] * 3)),
        ),
        Case(
            "image_size 1e300",
            "POST",
            sessions,
            e422,
            _calibration_with(ids, _set("image_size", [1e300, 1e300])),
        ),
        Case(
            "camera ../../x",
            "POST",
            sessions,
            e422,
            _calibration_with(ids, _set("name", "../../x")),
        ),
        Case("camera a/b", "POST", sessions, e422, _calibration_with(ids, _set("name", "a/b"))),
        Case(
            "extra camera key",
            "POST",
            sessions,
            e422,
            _calibration_with(ids, _set("secret", "x" * 1000)),
        ),
        Case(
            "20 MB calibration",
            "POST",
            sessions,
            e413,
            _calibration_with(ids, _set("blob", "y" * 20_000_000)),
        ),
        Case("date as a number", "GET", sessions, e422, params={"created_before": "0.5"}),
        Case("NUL in a query", "GET", sessions, e422, params={"created_before": "\x00"}),
        Case("NUL in the path", "GET", f"{API}/trials/{ids.trial_id}/uploads/a%00b", e422),
        Case(
            "10,000 multipart parts",
            "PUT",
            f"{API}/trials/{ids.trial_id}/uploads/cam0",
            frozenset({413, 422}),  # 413 where the upload limit is under ~800 kB
            files=10_000,
        ),
        Case("not JSON", "POST", subject, e422, b"{nope"),
    ]
    return out


def multipart(parts: int) -> tuple[bytes, str]:
    """A form with `parts` small `kind` fields, then a tiny file part."""
    boundary = "hostileboundary"
    field = f'--{boundary}\r\nContent-Disposition: form-data; name="kind"\r\n\r\nvideo\r\n'
    file = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="a.mp4"\r\n'
        f"Content-Type: application/octet-stream\r\n\r\nxx\r\n--{boundary}--\r\n"
    )
    return (field * parts + file).encode(), f"multipart/form-data; boundary={boundary}"


def request_args(case: Case, token: str) -> dict[str, Any]:
    """Keyword arguments for an httpx-style `client.request(case.method, case.path, ...)`."""
    headers = {"Authorization": f"Bearer {token}", **case.headers}
    body = case.body
    if case.files:
        body, content_type = multipart(case.files)
        headers["Content-Type"] = content_type
    elif body is not None:
        headers.setdefault("Content-Type", "application/json")
    return {"content": body, "params": case.params or None, "headers": headers}
