"""Core selects compiled once per dialect and run on the driver's own cursor.

The reads dashboards poll run several times a second per lab. Through the ORM each of their
statements cost about 0.25 ms of CPU (cache key, compiled-cache lookup, result metadata,
identity map); the same SQL on the DBAPI cursor costs a fifth of that. The statement is still
written in Core, so it is the same SQL on SQLite and PostgreSQL, and each column's value goes
through the column type's own result processor (UTC datetimes, enums, JSON on SQLite), so the
rows hold what the ORM would have put in its objects.

Bind values must need no bind processing (ints and strings): they are passed as they are.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, Dialect, Select
from sqlalchemy.types import TypeEngine


class DriverReadError(Exception):
    """The driver failed a read (the connection is invalidated if it was lost)."""


_Processors = tuple[Callable[[Any], Any] | None, ...]


@dataclass(frozen=True)
class _Compiled:
    sql: str
    #: Bind names in placeholder order for positional paramstyles (SQLite's `?`), else None.
    positions: tuple[str, ...] | None
    defaults: Mapping[str, Any]
    keys: tuple[str, ...]
    types: tuple[TypeEngine[Any], ...]


class DriverQuery:
    """`stmt` (a select of plain columns) compiled per dialect; `rows()` runs it."""

    def __init__(self, stmt: Select[Any]) -> None:
        self.stmt = stmt
        self._compiled: dict[tuple[str, str], _Compiled] = {}
        self._processors_by_dialect: dict[tuple[str, str], _Processors] = {}

    def _for(self, dialect: Dialect) -> _Compiled:
        key = (dialect.name, dialect.driver)
        compiled = self._compiled.get(key)
        if compiled is None:
            c = self.stmt.compile(dialect=dialect)
            columns = list(self.stmt.selected_columns)
            compiled = self._compiled[key] = _Compiled(
                sql=str(c),
                positions=tuple(c.positiontup or ()) if c.positional else None,
                # the values the statement carries itself (its LIMIT)
                defaults={n: b.effective_value for n, b in c.binds.items() if not b.required},
                keys=tuple(col.key for col in columns),
                types=tuple(col.type.dialect_impl(dialect) for col in columns),
            )
        return compiled

    def _processors(self, c: _Compiled, dialect: Dialect, cursor: Any) -> _Processors:
        """Each column's result processor, as SQLAlchemy picks it from the driver's type code
        (known once the statement has run). Read once: psycopg builds `description` anew on
        every access, which cost as much as the row values."""
        key = (dialect.name, dialect.driver)
        processors = self._processors_by_dialect.get(key)
        if processors is None:
            processors = self._processors_by_dialect[key] = tuple(
                t.result_processor(dialect, d[1])
                for t, d in zip(c.types, cursor.description, strict=True)
            )
        return processors

    def rows(self, conn: Connection, params: Mapping[str, Any]) -> list[dict[str, Any]]:
        """The rows as dicts keyed by column key, values as the ORM would load them."""
        c = self._for(conn.dialect)
        values = {**c.defaults, **params}
        args: Any = values if c.positions is None else tuple(values[n] for n in c.positions)
        raw = conn.connection.driver_connection
        try:
            cursor = raw.cursor()
            try:
                cursor.execute(c.sql, args)
                fetched = cursor.fetchall()
                processors = self._processors(c, conn.dialect, cursor)
            finally:
                cursor.close()
        except conn.dialect.loaded_dbapi.Error as err:
            if conn.dialect.is_disconnect(err, raw, None):
                conn.invalidate(err)
            raise DriverReadError(str(err)) from err
        keys = c.keys
        return [
            {
                k: (v if p is None or v is None else p(v))
                for k, p, v in zip(keys, processors, row, strict=True)
            }
            for row in fetched
        ]
