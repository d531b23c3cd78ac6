"""`markerflow users create` and `markerflow tokens create`: accounts on the configured database.

Both migrate the database first (MARKERFLOW_DATABASE_URL, or the SQLite file in
MARKERFLOW_DATA_DIR), so they work on a fresh install before `markerflow serve` ever ran.
"""

from __future__ import annotations

from typing import Annotated

import typer

from services.cli.errors import friendly, stderr

users_app = typer.Typer(help="Manage the API's users.", no_args_is_help=True)
tokens_app = typer.Typer(help="Manage API tokens.", no_args_is_help=True)


@users_app.callback()
def _users() -> None:
    """Manage the API's users (kept a group, so `users create` stays a subcommand)."""


@tokens_app.callback()
def _tokens() -> None:
    """Manage API tokens."""


def _database_url() -> str:
    from services.db.migrate import upgrade_head
    from services.settings import get_settings

    settings = get_settings()
    settings.ensure_dirs()
    upgrade_head(settings.database_url)
    return settings.database_url


def _fail(exc: Exception) -> typer.Exit:
    stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
    return typer.Exit(code=1)


def create_user(email: str, *, admin: bool = False, token_name: str = "default") -> tuple[int, str]:
    """Create a user and a first token; returns (user id, plaintext token)."""
    from services.db import accounts
    from services.db.engine import session_scope

    with session_scope(_database_url()) as db:
        user, issued = accounts.create_user_with_token(
            db, email=email, token_name=token_name, is_admin=admin
        )
        return user.id, issued.plaintext


def create_token(email: str, *, name: str = "cli") -> str:
    """A new token for an existing user; returns its plaintext."""
    from services.db import accounts
    from services.db.engine import session_scope
    from services.db.errors import NotFoundError

    with session_scope(_database_url()) as db:
        user = accounts.get_user_by_email(db, email)
        if user is None:
            raise NotFoundError("user", email)
        return accounts.create_token(db, user, name=name).plaintext


@users_app.command("create")
@friendly
def users_create(
    email: Annotated[str, typer.Argument(help="The user's email address.")],
    admin: Annotated[bool, typer.Option("--admin", help="Make the user an admin.")] = False,
) -> None:
    """Create a user and print a first API token (shown only this once)."""
    from services.db.errors import DataError

    try:
        user_id, token = create_user(email, admin=admin)
    except DataError as exc:
        raise _fail(exc) from None
    role = "admin" if admin else "user"
    stderr.print(f"created {role} {email.strip().lower()} (id {user_id}); token, shown once:")
    typer.echo(token)


@tokens_app.command("create")
@friendly
def tokens_create(
    email: Annotated[str, typer.Argument(help="The email of an existing user.")],
    name: Annotated[str, typer.Option("--name", help="A label for the token.")] = "cli",
) -> None:
    """Create an API token for a user and print it (shown only this once)."""
    from services.db.errors import DataError

    try:
        token = create_token(email, name=name)
    except DataError as exc:
        raise _fail(exc) from None
    stderr.print(f"token {name!r} for {email.strip().lower()}, shown once:")
    typer.echo(token)
