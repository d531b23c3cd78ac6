"""One error shape for every 4xx and 5xx: `{"detail": {"field": ..., "message": ...}}`.

Request validation keeps FastAPI's standard shape (`{"detail": [{"loc", "msg", ...}]}`),
whose `loc` names the field, with the `input` echoed back cut short (`input_policy.echo`).
The data layer's typed errors are mapped here, centrally. Messages are bounded too, and
what they quote of the request (a name, an email, a camera) is cut to
`input_policy.ECHO_CHARS` characters, as docs/service.md promises. A 405 lists every method its
path allows; an unhandled exception is logged and answers a plain 500.
"""

from __future__ import annotations

import errno
import logging
import re
from typing import Any

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError as SQLDataError
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

from pipeline.errors import CalibrationError
from services.api.input_policy import ECHO_CHARS, echo, echo_field
from services.db.errors import (
    ConflictError,
    FieldValidationError,
    IllegalTransitionError,
    NotFoundError,
)
from services.storage import ObjectNotFoundError, UploadTooLargeError

log = logging.getLogger(__name__)

#: Longest error message sent back (a message may quote the request).
MAX_MESSAGE_CHARS = 500
#: A quoted string, or a run of text with no space, longer than an echo: in a message these
#: are what it repeats of the request (the app's own words and field paths are shorter).
_LONG_ECHO = re.compile(
    f"'[^'\\n]{{{ECHO_CHARS + 1},}}'|\"[^\"\\n]{{{ECHO_CHARS + 1},}}\"|\\S{{{ECHO_CHARS + 1},}}"
)

_FIELD_PATH = re.compile(r"[a-z_][a-z0-9_]*(\.[a-z0-9_]+)+[.,;:)]?")


class ApiError(HTTPException):
    """An HTTP error whose detail names the offending field (or None for the request)."""

    def __init__(
        self,
        status_code: int,
        field: str | None,
        message: str,
        *,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(status_code, detail={"field": field, "message": message}, headers=headers)
        self.field = field
        self.message = message


def not_found(entity: str, entity_id: int | str) -> ApiError:
    return ApiError(status.HTTP_404_NOT_FOUND, f"{entity}_id", f"{entity} {entity_id} not found")


def _cut_echo(match: re.Match[str]) -> str:
    text = match.group()
    if len(text) <= 100 and _FIELD_PATH.fullmatch(text):
        return text  # a settings path the app names, e.g. triangulation.views.left_right.x
    if text[0] in "'\"" and text[-1] == text[0] and len(text) > 2:
        return text[0] + echo(text[1:-1]) + text[0]
    return echo(text)


def cut_echoes(message: str) -> str:
    """`message` with every long quoted string and every long unbroken run cut to an echo."""
    return _LONG_ECHO.sub(_cut_echo, message)


def _bounded(message: str) -> str:
    if len(message) <= MAX_MESSAGE_CHARS:
        return message
    return message[:MAX_MESSAGE_CHARS] + "..."


def _body(status_code: int, field: str | None, message: str) -> JSONResponse:
    return _body_with(status_code, {"field": field, "message": message}, {})


def _path_methods(app: FastAPI) -> list[tuple[re.Pattern[str], set[str]]]:
    cached = getattr(app.state, "path_methods", None)
    if cached is None:
        cached = [
            (
                re.compile("^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(path)) + "$"),
                {method.upper() for method in operations},
            )
            for path, operations in app.openapi()["paths"].items()
        ]
        app.state.path_methods = cached
    return cached


def _allowed_methods(request: Request) -> str:
    """Every method the spec gives this path (Starlette's 405 names only one route's)."""
    methods: set[str] = set()
    for pattern, allowed in _path_methods(request.app):
        if pattern.match(request.url.path):
            methods |= allowed
    return ", ".join(sorted(methods))


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail: Any = exc.detail
    if not (isinstance(detail, dict) and "message" in detail):
        # Starlette's own 404/405 and any plain HTTPException: wrap the string.
        detail = {"field": None, "message": str(detail)}
    headers = dict(exc.headers or {})
    if exc.status_code == status.HTTP_405_METHOD_NOT_ALLOWED:
        headers["Allow"] = _allowed_methods(request) or headers.get("Allow", "")
    return _body_with(exc.status_code, detail, headers)


def _body_with(status_code: int, detail: dict[str, Any], headers: dict[str, str]) -> JSONResponse:
    field = detail.get("field")
    message = _bounded(cut_echoes(str(detail["message"])))
    bounded = {"field": field and _bounded(echo_field(str(field))), "message": message}
    return JSONResponse({"detail": bounded}, status_code=status_code, headers=headers)


def _echo_input(value: Any) -> Any:
    if isinstance(value, str):
        return echo(value)
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int):
        # str() of an int of 4,300+ digits raises; the policy refuses those, bound it anyway.
        if abs(value) < 10**ECHO_CHARS:
            return value
        return f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>"
    if isinstance(value, float):
        return value if value == value and abs(value) != float("inf") else str(value)
    return f"<{type(value).__name__}>"  # objects and lists are not repeated back


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [
        {
            "type": str(error.get("type", "")),
            "loc": [p if isinstance(p, int) else echo(str(p)) for p in error.get("loc", ())],
            "msg": _bounded(str(error.get("msg", ""))),
            "input": _echo_input(error.get("input")),
        }
        for error in exc.errors()[:20]
    ]
    return JSONResponse({"detail": errors}, status_code=status.HTTP_422_UNPROCESSABLE_CONTENT)


async def _field_error(request: Request, exc: FieldValidationError) -> JSONResponse:
    return _body(status.HTTP_422_UNPROCESSABLE_CONTENT, exc.field, exc.message)


async def _conflict(request: Request, exc: ConflictError) -> JSONResponse:
    return _body(status.HTTP_409_CONFLICT, exc.field, exc.message)


async def _not_found(request: Request, exc: NotFoundError) -> JSONResponse:
    return _body(status.HTTP_404_NOT_FOUND, f"{exc.entity}_id", str(exc))


async def _transition(request: Request, exc: IllegalTransitionError) -> JSONResponse:
    return _body(status.HTTP_409_CONFLICT, "status", str(exc))


async def _calibration(request: Request, exc: CalibrationError) -> JSONResponse:
    # The message names the camera and the field, e.g. "camera 'cam2': field 'K' ...".
    return _body(status.HTTP_422_UNPROCESSABLE_CONTENT, "calibration", str(exc))


async def _too_large(request: Request, exc: UploadTooLargeError) -> JSONResponse:
    message = f"upload is larger than the {exc.max_bytes}-byte limit"
    return _body(status.HTTP_413_CONTENT_TOO_LARGE, "file", message)


async def _object_missing(request: Request, exc: ObjectNotFoundError) -> JSONResponse:
    log.error("stored object missing: %s", exc)
    return _body(status.HTTP_404_NOT_FOUND, None, "the stored file is missing")


async def _integrity(request: Request, exc: IntegrityError) -> JSONResponse:
    # A lost race against a concurrent write (unique or foreign key): retrying resolves it.
    log.warning("integrity error: %s", exc)
    return _body(status.HTTP_409_CONFLICT, None, "conflicts with a concurrent change; retry")


async def _sql_data(request: Request, exc: SQLDataError) -> JSONResponse:
    log.warning("database refused a value: %s", exc)
    return _body(
        status.HTTP_422_UNPROCESSABLE_CONTENT, None, "a value is out of range for the database"
    )


async def _os_error(request: Request, exc: OSError) -> JSONResponse:
    # Logged with its path; the client hears what to do, not where the server keeps files.
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        log.error("artifact store full: %s", exc)
        return _body(
            status.HTTP_507_INSUFFICIENT_STORAGE,
            None,
            "the server's artifact store is full; nothing was kept. Retry once space is freed",
        )
    log.error("storage I/O error: %s", exc)
    return _body(status.HTTP_503_SERVICE_UNAVAILABLE, None, "storage I/O error; retry later")


async def _internal(request: Request, exc: Exception) -> JSONResponse:
    # Starlette's ServerErrorMiddleware calls this, then re-raises: the server logs the
    # traceback. The client hears nothing of the exception.
    return _body(
        status.HTTP_500_INTERNAL_SERVER_ERROR,
        None,
        "internal server error; retry, or report it with the time of the request",
    )


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(FieldValidationError, _field_error)
    app.add_exception_handler(ConflictError, _conflict)
    app.add_exception_handler(NotFoundError, _not_found)
    app.add_exception_handler(IllegalTransitionError, _transition)
    app.add_exception_handler(CalibrationError, _calibration)
    app.add_exception_handler(UploadTooLargeError, _too_large)
    app.add_exception_handler(ObjectNotFoundError, _object_missing)
    app.add_exception_handler(IntegrityError, _integrity)
    app.add_exception_handler(SQLDataError, _sql_data)
    app.add_exception_handler(OSError, _os_error)
    app.add_exception_handler(Exception, _internal)
