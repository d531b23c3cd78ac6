"""The input policy, applied once at the edge to every request before a route sees it, and
before authentication (FastAPI reads a route's body before it solves its dependencies).

- Every body is at most `max_json_bytes` (413), counted as it arrives and never read whole
  first: a declared `Content-Length` above the limit is refused unread. The one exception is
  the upload route (`streamed`), which streams its multipart body to the store under its own
  upload size limit and part-count limit (services.api.multipart).
- A body FastAPI would parse as JSON (its own Content-Type rule, `is_json_type`, plus any
  type naming "json") is also at most `max_json_depth` levels deep (413), is UTF-8 by
  detection, whatever the header says (a UTF-16 or UTF-32 body is refused, with or without
  a BOM), and holds no lone UTF-16 surrogate (`"\\ud800"`), no NUL, no non-finite number
  (`NaN`, `Infinity`, `1e400`) and no integer of more than `MAX_INT_DIGITS` digits in any key
  or value (422 naming the field, e.g. `calibration.cameras.0.name`). Such values could be
  stored but never encoded back, be refused by PostgreSQL after the row was half-written, or
  (an integer of 4,300 digits) be refused by Python's own parser.
- The path and the query string hold no NUL and decode as UTF-8 (422 naming the parameter).

A JSON body is read here (it is small, being bounded) and handed on unchanged, so the routes'
own parsing and validation still apply. Errors repeat at most `ECHO_CHARS` characters of
what they refuse.
"""

from __future__ import annotations

import email.message
import json
import math
import re
from collections.abc import Sequence
from typing import Any
from urllib.parse import unquote_to_bytes

from fastapi import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: How much of a bad value an error message repeats.
ECHO_CHARS = 40
#: Longest integer literal in a JSON body: ids and counts need 19 digits at most, and Python
#: refuses to parse one of over 4,300 (a ValueError, which was a 500).
MAX_INT_DIGITS = 40
#: (method, path pattern) of routes that stream their own body under their own limit.
Streamed = Sequence[tuple[str, re.Pattern[str]]]
UPLOAD_HINT = "send files to the upload route, PUT /trials/{id}/uploads/{camera}"


class PolicyError(Exception):
    def __init__(self, status: int, field: str | None, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.field = field
        self.message = message


class BodyTooLarge(HTTPException):
    """Raised from `receive` while a route reads a body past the limit. An HTTPException, so
    FastAPI's body reading re-raises it (anything else there becomes a 400) and the app's
    handler answers 413 with the usual error body."""

    def __init__(self, limit: int) -> None:
        message = f"the request body is larger than the {limit}-byte limit; {UPLOAD_HINT}"
        super().__init__(413, detail={"field": None, "message": message})


class _NonFinite:
    """Stands in for NaN/Infinity while parsing, so the walk can name the field."""

    def __init__(self, text: str) -> None:
        self.text = text


class _HugeInt:
    """Stands in for an integer of too many digits (never converted), so the walk can name
    the field."""

    def __init__(self, digits: int) -> None:
        self.digits = digits


def echo(value: str) -> str:
    """`value` cut to a few characters, safe to put in an error message."""
    cut = value[:ECHO_CHARS] + ("..." if len(value) > ECHO_CHARS else "")
    return cut.encode("utf-8", "backslashreplace").decode("utf-8")


def echo_field(path: str) -> str:
    """A dotted field path with each part cut as an echo: its keys may be the client's."""
    return ".".join(echo(part) for part in path.split(".", 32)[:32])


def bad_text(value: str) -> str | None:
    """Why `value` cannot be stored as text, or None if it can."""
    if "\x00" in value:
        return "must not contain a NUL character"
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return "must not contain a lone UTF-16 surrogate (e.g. \\ud800); send valid Unicode"
    return None


def _field(path: tuple[str, ...]) -> str | None:
    return ".".join(path) if path else None


def check_json(value: Any, max_depth: int) -> None:
    """PolicyError for the first value breaking the policy. Iterative: no recursion limit."""
    stack: list[tuple[Any, tuple[str, ...], int]] = [(value, (), 1)]
    while stack:
        node, path, depth = stack.pop()
        if isinstance(node, dict | list):
            if depth > max_depth:
                raise PolicyError(
                    413, _field(path), f"nested deeper than {max_depth} levels; flatten it"
                )
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for key, child in items:
                if isinstance(key, str) and (why := bad_text(key)) is not None:
                    raise PolicyError(422, _field(path), f"key {echo(key)!r} {why}")
                stack.append((child, (*path, str(key)), depth + 1))
        elif isinstance(node, str):
            if (why := bad_text(node)) is not None:
                raise PolicyError(422, _field(path), why)
        elif isinstance(node, _NonFinite) or (isinstance(node, float) and not math.isfinite(node)):
            raise PolicyError(422, _field(path), "must be a finite number")
        elif isinstance(node, _HugeInt):
            raise PolicyError(
                422,
                _field(path),
                f"an integer of {node.digits} digits (at most {MAX_INT_DIGITS}); send one in range",
            )


def _parse_int(text: str) -> int | _HugeInt:
    digits = len(text.lstrip("-"))
    return _HugeInt(digits) if digits > MAX_INT_DIGITS else int(text)


def parse_json(body: bytes, max_depth: int) -> Any:
    """The body parsed as FastAPI will parse it (Starlette's `json.loads(bytes)`), or None
    where that fails alike: FastAPI then answers with its own "JSON decode error" 422."""
    # json.loads(bytes) picks UTF-16/32 from NUL bytes or a BOM: refuse them by the same test.
    encoding = json.detect_encoding(body)
    if encoding not in ("utf-8", "utf-8-sig"):
        raise PolicyError(
            422, None, f"the body looks like {encoding.upper()}; send it as UTF-8, without a BOM"
        )
    try:
        text = body.decode(encoding)  # utf-8-sig drops a UTF-8 BOM, as json.loads(bytes) does
    except UnicodeDecodeError as exc:
        raise PolicyError(422, None, f"the body is not valid UTF-8 (byte {exc.start})") from None
    try:
        value = json.loads(text, parse_constant=_NonFinite, parse_int=_parse_int)
    except RecursionError:
        raise PolicyError(413, None, f"nested deeper than {max_depth} levels") from None
    except json.JSONDecodeError:
        return None
    except ValueError as exc:  # anything else the parser raises is the body's fault too
        raise PolicyError(422, None, f"the body is not valid JSON: {echo(str(exc))}") from None
    check_json(value, max_depth)
    return value


def check_url(scope: Scope) -> None:
    raw_path = scope.get("raw_path") or scope.get("path", "").encode("utf-8", "surrogateescape")
    if b"%00" in raw_path or b"\x00" in raw_path:
        raise PolicyError(422, "path", "the path must not contain a NUL character")
    query: bytes = scope.get("query_string", b"")
    for pair in query.split(b"&"):
        if not pair:
            continue
        name, _, value = pair.partition(b"=")
        label = unquote_to_bytes(name.replace(b"+", b" ")).decode("utf-8", "replace")[:ECHO_CHARS]
        for raw in (name, value):
            decoded = unquote_to_bytes(raw.replace(b"+", b" "))
            if b"\x00" in decoded:
                raise PolicyError(422, label, "must not contain a NUL character")
            try:
                decoded.decode("utf-8")
            except UnicodeDecodeError:
                raise PolicyError(422, label, "is not valid UTF-8") from None


def is_json_type(value: str) -> bool:
    """Whether a body of this Content-Type is checked as JSON: whenever FastAPI would parse
    it as JSON (fastapi.routing reads the type with email.message, whose str.strip drops
    U+00A0 and U+0085 too), and whenever the type names "json" at all."""
    message = email.message.Message()
    message["content-type"] = value
    if message.get_content_maintype() == "application":
        subtype = message.get_content_subtype()
        if subtype == "json" or subtype.endswith("+json"):
            return True
    return "json" in value.split(";", 1)[0].lower()


def _is_json(scope: Scope) -> bool:
    # Every Content-Type header counts (Starlette reads the first, a proxy may read another).
    return any(
        is_json_type(value.decode("latin-1"))
        for name, value in scope.get("headers", ())
        if name == b"content-type"
    )


def _declared_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


class InputPolicy:
    """ASGI middleware enforcing the policy above on HTTP requests."""

    def __init__(
        self,
        app: ASGIApp,
        *,
        max_json_bytes: int,
        max_json_depth: int,
        streamed: Streamed = (),
    ) -> None:
        self.app = app
        self.max_json_bytes = max_json_bytes
        self.max_json_depth = max_json_depth
        self.streamed = tuple(streamed)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        try:
            check_url(scope)
            if not self._streams_itself(scope):
                limit = self.max_json_bytes
                declared = _declared_length(scope)
                if declared is not None and declared > limit:
                    raise PolicyError(413, None, _too_large(scope, limit))
                if _is_json(scope):
                    receive = await self._checked_body(scope, receive)
                else:
                    receive = _counted(receive, limit)
        except PolicyError as exc:
            await _refuse(exc, send)
            return
        await self.app(scope, receive, send)

    def _streams_itself(self, scope: Scope) -> bool:
        method, path = scope.get("method", ""), scope.get("path", "")
        return any(method == m and pattern.fullmatch(path) for m, pattern in self.streamed)

    async def _checked_body(self, scope: Scope, receive: Receive) -> Receive:
        limit = self.max_json_bytes
        chunks: list[bytes] = []
        size = 0
        more = True
        while more:
            message = await receive()
            if message["type"] == "http.disconnect":
                return _replay([message], receive)
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > limit:
                raise PolicyError(413, None, _too_large(scope, limit))
            chunks.append(chunk)
            more = message.get("more_body", False)
        body = b"".join(chunks)
        if body:
            parse_json(body, self.max_json_depth)
        return _replay([{"type": "http.request", "body": body, "more_body": False}], receive)


def _too_large(scope: Scope, limit: int) -> str:
    kind = "JSON body" if _is_json(scope) else "request body"
    return f"the {kind} is larger than the {limit}-byte limit; {UPLOAD_HINT}"


def _counted(receive: Receive, limit: int) -> Receive:
    """`receive`, refusing (BodyTooLarge) once more than `limit` body bytes have come: a body
    is counted as the route reads it, never held here."""
    size = 0

    async def counted() -> Message:
        nonlocal size
        message = await receive()
        if message["type"] == "http.request":
            size += len(message.get("body", b""))
            if size > limit:
                raise BodyTooLarge(limit)
        return message

    return counted


def _replay(messages: list[Message], then: Receive) -> Receive:
    """The messages already read, then the client's own (a later disconnect)."""
    pending = list(messages)

    async def receive() -> Message:
        if pending:
            return pending.pop(0)
        return await then()

    return receive


async def _refuse(exc: PolicyError, send: Send) -> None:
    field = exc.field and echo_field(exc.field)
    body = json.dumps({"detail": {"field": field, "message": exc.message}}).encode()
    await send(
        {
            "type": "http.response.start",
            "status": exc.status,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})
