"""Alembic environment: the URL comes from `-x url=...`, then the caller's Config
attributes (services.db.migrate), then MARKERFLOW_DATABASE_URL via get_settings()."""

from __future__ import annotations

from logging.config import fileConfig

from alembic import context
from sqlalchemy import Connection, text

from services.db import tables  # noqa: F401  (registers every table on Base.metadata)
from services.db.base import Base
from services.db.engine import make_engine
from services.settings import get_settings

# Any constant works; it only has to be the same for every process running migrations.
PG_MIGRATION_LOCK_ID = 0x6D666C6F77

config = context.config
if config.config_file_name is not None and config.attributes.get("configure_logger", True):
    fileConfig(config.config_file_name, disable_existing_loggers=False)


def database_url() -> str:
    url = context.get_x_argument(as_dictionary=True).get("url")
    return url or config.attributes.get("database_url") or get_settings().database_url


def _configure(**kwargs: object) -> None:
    context.configure(
        target_metadata=Base.metadata,
        render_as_batch=True,  # SQLite can only ALTER by rebuilding the table
        compare_type=True,
        **kwargs,
    )


def run_migrations_offline() -> None:
    _configure(url=database_url(), literal_binds=True, dialect_opts={"paramstyle": "named"})
    with context.begin_transaction():
        context.run_migrations()


def _check_sqlite_foreign_keys(connection: Connection) -> None:
    # Foreign keys are off while migrating (see make_engine); make sure nothing dangles.
    problems = connection.execute(text("PRAGMA foreign_key_check")).fetchall()
    if problems:
        raise RuntimeError(f"foreign key violations after migrating: {problems[:5]}")


def run_migrations_online() -> None:
    engine = make_engine(database_url(), sqlite_foreign_keys=False)
    try:
        with engine.connect() as connection:
            _configure(connection=connection)
            with context.begin_transaction():
                if connection.dialect.name == "postgresql":
                    # API and worker may both run the prestart step; let one migrate at a time.
                    connection.execute(
                        text("SELECT pg_advisory_xact_lock(:id)"), {"id": PG_MIGRATION_LOCK_ID}
                    )
                context.run_migrations()
            if connection.dialect.name == "sqlite":
                _check_sqlite_foreign_keys(connection)
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
