"""Typed errors raised by the data layer; the API maps each to one HTTP status."""

from __future__ import annotations


class DataError(Exception):
    """Base for every error the data layer raises on purpose."""


class FieldValidationError(DataError, ValueError):
    """A value is out of range or malformed; `field` names the offending input (422)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class ConflictError(DataError):
    """The write would break a uniqueness rule, e.g. a second user with the same email (409)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class NotFoundError(DataError, LookupError):
    """A row the caller named by id does not exist (404)."""

    def __init__(self, entity: str, entity_id: int | str) -> None:
        super().__init__(f"{entity} {entity_id} not found")
        self.entity = entity
        self.entity_id = entity_id


class IllegalTransitionError(DataError):
    """A status change the life cycle does not allow, e.g. created -> done (409)."""

    def __init__(self, current: str, target: str) -> None:
        super().__init__(f"illegal status transition {current} -> {target}")
        self.current = current
        self.target = target
