"""The `big_bodies` part of `markerflow bench faults`: what a 192 MB body costs a running
`markerflow serve` in memory, for each content type, with and without a token.

Each body is streamed to `POST /subjects` (a JSON route) in 1 MiB chunks. Before each, the
serve process's peak RSS is reset (`/proc/<pid>/clear_refs`, 5); after it, the peak
(`VmHWM`) less the RSS before is the growth that body caused. The server should refuse
every one of them early (413 or 401/415), so the growth should stay under `LIMIT_MB`.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx

from benchmarks.fault_stack import ServeStack

BODY_MB = 192
LIMIT_MB = 100.0
CHUNK = 1024 * 1024
BOUNDARY = "bigbodyboundary"
#: The content types sent; the last is the reproducer of a type the policy did not parse.
CONTENT_TYPES = (
    "application/json",
    "text/plain",
    "application/octet-stream",
    f"multipart/form-data; boundary={BOUNDARY}",
    "application/json\xa0",
)


def _status_kb(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1])
    raise RuntimeError(f"/proc/{pid}/status has no {field}")


def _reset_peak(pid: int) -> bool:
    try:
        Path(f"/proc/{pid}/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def _body(content_type: str) -> Iterator[bytes]:
    head, tail = b"", b""
    if content_type.startswith("multipart/"):
        head = (
            f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="file"; filename="b.bin"\r\n'
            "Content-Type: application/octet-stream\r\n\r\n"
        ).encode()
        tail = f"\r\n--{BOUNDARY}--\r\n".encode()
    elif content_type.startswith("application/json"):
        head, tail = b'{"name": "', b'"}'
    yield head
    chunk = b"a" * CHUNK
    for _ in range(BODY_MB * 1024 * 1024 // CHUNK):
        yield chunk
    yield tail


def _send(stack: ServeStack, content_type: str, token: str | None) -> dict[str, Any]:
    pid = stack.serve.pid if stack.serve else 0
    before_kb = _status_kb(pid, "VmRSS")
    exact = _reset_peak(pid)
    headers = {"Content-Type": content_type.encode("latin-1")}
    if token:
        headers["Authorization"] = f"Bearer {token}".encode()
    outcome: dict[str, Any] = {"content_type": content_type, "token": bool(token)}
    try:
        response = httpx.post(
            f"{stack.base_url}/api/v1/subjects",
            content=_body(content_type),
            headers=headers,
            timeout=120,
        )
        outcome["status"] = response.status_code
    except httpx.HTTPError as exc:  # refused mid-body: the server closed the connection
        outcome["status"] = None
        outcome["error"] = type(exc).__name__
    peak_kb = _status_kb(pid, "VmHWM" if exact else "VmRSS")
    outcome["rss_before_mb"] = round(before_kb / 1024, 1)
    outcome["growth_mb"] = round((peak_kb - before_kb) / 1024, 1)
    outcome["peak_exact"] = exact
    return outcome


def big_bodies(stack: ServeStack) -> dict[str, Any]:
    """One 192 MB body per content type, without and with a valid token."""
    sent = [
        _send(stack, content_type, token)
        for token in (None, stack.token())
        for content_type in CONTENT_TYPES
    ]
    worst = max(s["growth_mb"] for s in sent)
    return {
        "body_mb": BODY_MB,
        "limit_mb": LIMIT_MB,
        "worst_growth_mb": worst,
        "within_limit": worst < LIMIT_MB,
        "server_errors_5xx": sum((s["status"] or 0) >= 500 for s in sent),
        "bodies": sent,
    }
