"""What the OpenAPI spec says beyond what FastAPI derives: the error bodies every route can
answer with (the app's own `{"detail": {"field", "message"}}` and FastAPI's validation list,
both possible as a 422), and the limits the input policy enforces on every request, in the
description and, for path and query parameters (never NUL), as a pattern on each."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from services.api.input_policy import ECHO_CHARS, MAX_INT_DIGITS
from services.api.schemas.common import NO_NUL, ErrorBody, ValidationBody
from services.settings import Settings

ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    **{code: {"model": ErrorBody} for code in (400, 401, 403, 404, 409, 413, 415, 503, 507)},
    422: {
        "model": ErrorBody | ValidationBody,
        "description": "a value breaks a rule: `{detail: {field, message}}` from the app, "
        "or FastAPI's `{detail: [{loc, msg, ...}]}` for the request's shape",
    },
    429: {"model": ErrorBody, "description": "too many failed authentications; see Retry-After"},
}


def limits_text(settings: Settings) -> str:
    return (
        "**Limits, on every request:** a body other than an upload is at most "
        f"{settings.max_json_bytes} bytes, counted before authentication, and a JSON body "
        f"at most {settings.max_json_depth} levels deep (413); JSON is UTF-8 whatever the "
        "Content-Type says; text must be valid Unicode with no lone surrogate and no NUL, "
        f"numbers finite, integers at most {MAX_INT_DIGITS} digits, and booleans are not "
        "numbers (422 naming the field); uploads are at most "
        f"{settings.max_upload_bytes} bytes (413). After {settings.auth_failures_per_minute} "
        "wrong tokens in a minute, further wrong tokens from that address get 429 with "
        "Retry-After (a valid token is never refused for them). Errors repeat "
        f"at most {ECHO_CHARS} characters of a value they refuse."
    )


def install_openapi(app: FastAPI, settings: Settings) -> None:
    """Make `app.openapi()` state the limits (in the description) and cache the schema."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = get_openapi(
                title=app.title,
                version=app.version,
                summary=app.summary,
                description=limits_text(settings),
                routes=app.routes,
            )
            _no_nul_in_parameters(app.openapi_schema)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def _string_schemas(schema: dict[str, Any]) -> list[dict[str, Any]]:
    """The string schemas in a parameter's schema, through `anyOf` (`str | None`)."""
    if schema.get("type") == "string":
        return [schema]
    return [s for branch in schema.get("anyOf", []) for s in _string_schemas(branch)]


def _no_nul_in_parameters(spec: dict[str, Any]) -> None:
    """The input policy refuses NUL in every path and query parameter: say so with a pattern
    on each free-text one (an enum, a format or a pattern of its own already excludes NUL)."""
    for operations in spec.get("paths", {}).values():
        for operation in operations.values():
            for parameter in operation.get("parameters", []):
                if parameter.get("in") not in ("path", "query"):
                    continue
                for schema in _string_schemas(parameter.get("schema", {})):
                    if not {"enum", "format", "pattern", "const"} & schema.keys():
                        schema["pattern"] = NO_NUL
