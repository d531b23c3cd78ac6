"""One error shape for every 4xx: `{"detail": {"field": ..., "message": ...}}`.

Request validation keeps FastAPI's standard shape (`{"detail": [{"loc", "msg", ...}]}`),
whose `loc` names the field. The data layer's typed errors are mapped here, centrally.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, HTTPException, Request, status
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError as SQLDataError
from sqlalchemy.exc import IntegrityError
from starlette.exceptions import HTTPException as StarletteHTTPException

from pipeline.geometry_errors import CalibrationError
from services.db.errors import (
    ConflictError,
    FieldValidationError,
    IllegalTransitionError,
    NotFoundError,
)
from services.storage import ObjectNotFoundError, UploadTooLargeError

log = logging.getLogger(__name__)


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


def _body(status_code: int, field: str | None, message: str) -> JSONResponse:
    return JSONResponse({"detail": {"field": field, "message": message}}, status_code=status_code)


async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    detail: Any = exc.detail
    if not (isinstance(detail, dict) and "message" in detail):
        # Starlette's own 404/405 and any plain HTTPException: wrap the string.
        detail = {"field": None, "message": str(detail)}
    return JSONResponse({"detail": detail}, status_code=exc.status_code, headers=exc.headers)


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


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(FieldValidationError, _field_error)
    app.add_exception_handler(ConflictError, _conflict)
    app.add_exception_handler(NotFoundError, _not_found)
    app.add_exception_handler(IllegalTransitionError, _transition)
    app.add_exception_handler(CalibrationError, _calibration)
    app.add_exception_handler(UploadTooLargeError, _too_large)
    app.add_exception_handler(ObjectNotFoundError, _object_missing)
    app.add_exception_handler(IntegrityError, _integrity)
    app.add_exception_handler(SQLDataError, _sql_data)
