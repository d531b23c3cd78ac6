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
    anonymous: bool = False  # sent with no token: the policy answers before authentication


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
    out += policy_round_two(ids)
    out += data_checks(ids)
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
    headers = {} if case.anonymous else {"Authorization": f"Bearer {token}"}
    headers.update(case.headers)
    body = case.body
    if case.files:
        body, content_type = multipart(case.files)
        headers["Content-Type"] = content_type
    elif body is not None:
        headers.setdefault("Content-Type", "application/json")
    # Latin-1 bytes, so a header may carry a byte such as 0xA0 (httpx encodes str as ASCII).
    raw_headers = {name: value.encode("latin-1") for name, value in headers.items()}
    return {"content": body, "params": case.params or None, "headers": raw_headers}


# --- issue 27, items 2, 3 and 8: the input policy, round two ------------------------------


def policy_round_two(ids: Ids) -> list[Case]:
    """Huge integers (Python refuses 4,300+ digits: a 500), Content-Types FastAPI parses as
    JSON but the policy did not (0xA0, 0x85 after the type), bodies of every type past the
    size limit before authentication, and UTF-16/32 bodies; `(anon)`: sent with no token."""
    subject, tokens = f"{API}/subjects", f"{API}/auth/tokens"
    e422, e413 = frozenset({422}), frozenset({413})
    good = {"name": "S", "height_m": 1.7, "mass_kg": 60}
    huge, text = b"9" * 4301, _raw(good).decode()
    big, deep = _raw({**good, "notes": "x" * 5_000_000}), b"[" * 50_000 + b"]" * 50_000
    nan = b'{"name":"S","height_m":NaN,"mass_kg":60}'

    def post(name: str, path: str, code: frozenset[int], body: bytes, **kw: Any) -> Case:
        return Case(
            name + (" (anon)" if kw.get("anonymous") else ""), "POST", path, code, body, **kw
        )

    out = [
        post("4301-digit name", subject, e422, b'{"name":' + huge + b"}"),
        post("4301-digit name", subject, e422, b'{"name":' + huge + b"}", anonymous=True),
        post("4301-digit token name", tokens, e422, b'{"name":' + huge + b"}", anonymous=True),
        post("-4301-digit token name", tokens, e422, b'{"name":-' + huge + b"}"),
        post("41-digit extra value", subject, e422, _raw(good)[:-1] + b',"x":' + b"1" * 41 + b"}"),
        post("40-digit height", subject, e422, _raw({**good, "height_m": 10**39})),
        post("UTF-8 BOM is UTF-8", subject, frozenset({201}), b"\xef\xbb\xbf" + _raw(good)),
        post("UTF-16BE, no BOM", subject, e422, text.encode("utf-16-be"), anonymous=True),
    ]
    for codec in ("utf-16-be", "utf-16-le", "utf-16", "utf-32", "utf-32-be"):
        out.append(post(f"{codec} body", subject, e422, text.encode(codec)))
    for spelling in ("application/json\xa0", "application/json\x85", "Application/JSON ; x=1"):
        header, label = {"Content-Type": spelling}, ascii(spelling)
        out += [
            post(f"5 MB body as {label}", subject, e413, big, headers=header),
            post(f"50,000-deep as {label}", subject, e413, deep, headers=header),
            post(f"NaN as {label}", subject, e422, nan, headers=header),
            post(f"UTF-16BE as {label}", subject, e422, text.encode("utf-16-be"), headers=header),
        ]
    many = b"x" * 2_000_000
    for kind in ("text/plain", "application/octet-stream", 'x/y;;="', "text/json\x85"):
        header, label = {"Content-Type": kind}, ascii(kind)
        out.append(post(f"2 MB {label}", subject, e413, many, headers=header, anonymous=True))
        out.append(post(f"2 MB {label}", tokens, e413, many, headers=header))
    form = {"Content-Type": "multipart/form-data; boundary=b"}
    out.append(post("2 MB form to a JSON route", subject, e413, many, headers=form, anonymous=True))
    return out


# --- issue 27, items 4 and 7: keypoint files checked against what they claim, and data ---
# --- that is wrong refused at submission, not failed in the worker ----------------------


def _npy(array: Any = None, *, header: dict[str, Any] | None = None, data: bytes = b"") -> bytes:
    import io

    import numpy as np  # here: the rest of the corpus needs no numpy

    buffer = io.BytesIO()
    if array is not None:
        np.lib.format.write_array(buffer, np.asarray(array), allow_pickle=False)
    else:
        np.lib.format.write_array_header_1_0(buffer, header)
        buffer.write(data)
    return buffer.getvalue()


def keypoint_npz(keypoints: bytes, layout: str = "body-25") -> bytes:
    """An NPZ of a ``keypoints.npy`` member (as given: it may lie) and a layout."""
    import io
    import zipfile

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("keypoints.npy", keypoints)
        zf.writestr("layout.npy", _npy(layout))
    return buffer.getvalue()


def hostile_npzs() -> dict[str, tuple[bytes, int]]:
    """The issue's keypoint files, each with the status its upload must get."""
    import numpy as np

    claim = {"descr": "<f8", "fortran_order": False, "shape": (10**9, 25, 3)}
    person = np.concatenate([np.full((30, 25, 2), 100.0), np.full((30, 25, 1), 0.9)], axis=2)
    huge = person.copy()
    huge[..., :2] = 1e300
    return {
        # 6.7 kB claiming (1e9, 25, 3): stored as 1e9 frames, then a 559 GiB MemoryError.
        "header claims 1e9 frames": (keypoint_npz(_npy(header=claim, data=bytes(6000))), 422),
        # 300,000 frames in 175 kB (180 MB inflated); 413 as well where the upload limit is lower.
        "300,000 frames": (keypoint_npz(_npy(np.zeros((300_000, 25, 3)))), 413),
        # Over the frame cap by one, small enough for any upload limit (float32 zeros).
        "100,001 frames": (keypoint_npz(_npy(np.zeros((100_001, 25, 3), np.float32))), 413),
        "all NaN": (keypoint_npz(_npy(np.full((30, 25, 3), np.nan))), 422),
        "1e300 coordinates": (keypoint_npz(_npy(huge)), 422),
    }


def _upload(filename: str, content: bytes) -> tuple[bytes, dict[str, str]]:
    boundary = "datacheckboundary"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"'
        "\r\nContent-Type: application/octet-stream\r\n\r\n"
    )
    body = head.encode() + content + f"\r\n--{boundary}--\r\n".encode()
    return body, {"Content-Type": f"multipart/form-data; boundary={boundary}"}


def _nested_doc(path: str, value: Any) -> dict[str, Any]:
    doc: Any = value
    for key in reversed(path.split(".")):
        doc = {key: doc}
    return doc


def data_checks(ids: Ids) -> list[Case]:
    """Keypoint uploads that lie about their size or hold nothing usable, two cameras at one
    place, and run settings out of their bounds or contradicting each other."""
    camera = ids.calibration["cameras"][0]["name"]
    upload = f"{API}/trials/{ids.trial_id}/uploads/{camera}"
    process = f"{API}/trials/{ids.trial_id}/process"
    e422 = frozenset({422})
    out = []
    for name, (content, code) in hostile_npzs().items():
        body, headers = _upload("cam.npz", content)
        out.append(Case(f"NPZ: {name}", "PUT", upload, frozenset({code}), body, headers=headers))
    doc = copy.deepcopy(ids.calibration)
    first, second = doc["cameras"][:2]
    second.update(R=first["R"], t=first["t"])  # a camera's extrinsics pasted into another's
    out.append(
        Case(
            "two cameras at one place",
            "POST",
            f"{API}/sessions",
            e422,
            _raw({"subject_id": ids.subject_id, "calibration": doc}),
        )
    )
    out.append(
        Case(
            "min_factor 5 > max_factor 0.1",
            "POST",
            process,
            e422,
            _raw({"scaling": {"min_factor": 5, "max_factor": 0.1}}),
        )
    )
    for path, value in (
        ("scaling.static_window.window_step_s", -1e308),
        ("scaling.static_window.start_threshold_mm", -1e308),
        ("scaling.static_window.threshold_step_mm", -1e308),
        ("scaling.static_window.max_threshold_mm", -1e308),
        ("triangulation.views.left_right.min_gain", -1e308),
        ("triangulation.views.left_right.min_gain_px", -1e308),
        ("sync.min_motion", 1e10),
        ("scaling.static_window.min_window_s", 5.0),  # above window_s 1
        ("ik.task_weights", [["pelvis_tx", -1.0]]),
    ):
        out.append(Case(f"{path} {value}", "POST", process, e422, _raw(_nested_doc(path, value))))
    return out
