"""Shared schema pieces: ids, safe text, strict numbers and dates, pages and error bodies.

The input policy (services.api.input_policy) already refuses lone surrogates, NUL and
non-finite numbers in JSON bodies; these types say the same in the OpenAPI schema (`Text`
carries a pattern without NUL) and hold for query parameters and form fields too. Booleans
are not numbers, and dates are ISO 8601 strings, never numbers (pydantic would read `0.5` as
a Unix time).
"""

from __future__ import annotations

import re
from datetime import datetime
from typing import Annotated, Any, Generic, TypeVar

from fastapi import Query
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

from services.api.input_policy import bad_text

T = TypeVar("T")


def _safe_text(value: str) -> str:
    if (why := bad_text(value)) is not None:
        raise ValueError(why)
    return value


#: No NUL anywhere (the input policy refuses it): the spec says so with this pattern.
NO_NUL = r"^[^\x00]*$"
#: What Python's str.strip() removes, spelled out: `\s` means something else in each of
#: the regex engines involved (pydantic's Rust, the spec's ECMA-262, clients' Python).
SPACE = r"\t-\r\x1c-\x20\x85\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000"
#: At least one character that is neither white space nor NUL, and no NUL.
NOT_BLANK = rf"^[^\x00]*[^{SPACE}\x00][^\x00]*$"

#: Checks what a pattern cannot (lone surrogates). It goes after the pattern: pydantic
#: leaves out of the spec a pattern that comes after a validator, yet enforces it.
SAFE_TEXT = AfterValidator(_safe_text)
#: Text; a length limit may be added around it (Annotated[Text, Field(max_length=...)]), but
#: a different pattern needs its own type, as Name does.
Text = Annotated[str, Field(pattern=NO_NUL), SAFE_TEXT]
MAX_NAME = 200
#: 1-200 characters, at least one not white space (names are stored stripped).
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME, pattern=NOT_BLANK), SAFE_TEXT]
#: A finite number; true/false are refused rather than read as 1/0.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]


def _integral(value: object) -> object:
    # JSON Schema counts 5.0 as an integer; a strict int alone would refuse it.
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


#: Makes a strict int a JSON body's integer: 5 or 5.0, never "5" or true. It goes last,
#: after the bounds: bounds added after a validator show in the spec as "ge", not "minimum".
INTEGRAL = BeforeValidator(_integral)
Integer = Annotated[int, Field(strict=True), INTEGRAL]
# Ids are INTEGER columns; larger values would reach PostgreSQL as an overflow error.
MAX_ID = 2**31 - 1
#: An id in a JSON body.
Id = Annotated[int, Field(strict=True, ge=1, le=MAX_ID), INTEGRAL]
#: An id in a query string (text, so read leniently: "5").
QueryId = Annotated[int, Field(ge=1, le=MAX_ID)]


_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")


def _iso_only(value: object) -> object:
    if isinstance(value, int | float) or (isinstance(value, str) and _NUMBER.match(value)):
        raise ValueError("must be an ISO 8601 date-time string, e.g. 2026-01-31T12:00:00Z")
    return value


DateTime = Annotated[datetime, BeforeValidator(_iso_only)]
#: A list's date range, `created_after <= created_at < created_before`.
CreatedAfter = Annotated[DateTime | None, Query(description="timezone-aware")]
CreatedBefore = Annotated[
    DateTime | None,
    Query(description="timezone-aware; before `created_after`: an empty page"),
]


class PublicModel(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class Page(BaseModel, Generic[T]):
    data: list[T]
    count: int = Field(description="rows matching the filters, ignoring skip/limit")


class ErrorDetail(BaseModel):
    field: str | None
    message: str


class ErrorBody(BaseModel):
    detail: ErrorDetail


class ValidationIssue(BaseModel):
    """One problem FastAPI's request validation found; `loc` names the field."""

    type: str
    loc: list[str | int]
    msg: str
    input: Any = Field(default=None, description="the value refused, cut short")


class ValidationBody(BaseModel):
    detail: list[ValidationIssue]
