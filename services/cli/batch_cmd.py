"""`markerflow batch reprocess` and `markerflow batch show`: batches through the REST API."""

from __future__ import annotations

import functools
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Annotated, Any, ParamSpec, TypeVar

import typer

from pipeline.config import help_text
from services.cli.errors import friendly, stderr

batch_app = typer.Typer(help="Re-run many trials with new settings.", no_args_is_help=True)

P = ParamSpec("P")
R = TypeVar("R")

TokenOpt = Annotated[
    str, typer.Option("--token", envvar="MARKERFLOW_TOKEN", help="API token (mf_...).")
]
UrlOpt = Annotated[str, typer.Option("--url", envvar="MARKERFLOW_URL", help="The API's base URL.")]
DEFAULT_URL = "http://127.0.0.1:8000"


def _api_errors(func: Callable[P, R]) -> Callable[P, R]:
    """The API's errors and unreachable servers as one `error:` line and exit code 1."""
    import httpx

    from services.client import ApiResponseError

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except ApiResponseError as exc:
            stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(code=1) from None
        except httpx.HTTPError as exc:
            stderr.print(
                f"[bold red]error:[/] cannot reach the API: {exc}", highlight=False, soft_wrap=True
            )
            raise typer.Exit(code=1) from None

    return wrapper


def parse_date(text: str, option: str) -> datetime:
    """An ISO date or date-time; naive values are UTC."""
    try:
        value = datetime.fromisoformat(text.strip())
    except ValueError:
        raise typer.BadParameter(
            f"not an ISO date or date-time: {text!r}", param_hint=option
        ) from None
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


def build_request(
    *,
    sessions: list[int] | None,
    trials: list[int] | None,
    since: str | None,
    until: str | None,
    enhancer_was: str | None,
    enhancer: str | None,
    cutoff_hz: float | None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The (filter, settings) bodies of POST /batches."""
    flt: dict[str, Any] = {}
    if sessions:
        flt["session_ids"] = list(sessions)
    if trials:
        flt["trial_ids"] = list(trials)
    if since:
        flt["created_after"] = parse_date(since, "--since").isoformat()
    if until:
        flt["created_before"] = parse_date(until, "--until").isoformat()
    if enhancer_was:
        flt["enhancer"] = enhancer_was
    if not flt:
        raise typer.BadParameter(
            "give at least one of --session, --trial, --since, --until, --enhancer-was"
        )
    settings: dict[str, Any] = {}
    if enhancer is not None:
        settings["enhancer"] = {"model": enhancer}
    if cutoff_hz is not None:
        settings["filter"] = {"cutoff_hz": cutoff_hz}
    return flt, settings


def _counts_line(batch: dict[str, Any]) -> str:
    counts = batch.get("counts", {})
    parts = [f"{status} {n}" for status, n in counts.items() if n]
    return f"{batch['run_count']} run(s)" + (f": {', '.join(parts)}" if parts else "")


@batch_app.command("reprocess")
@friendly
@_api_errors
def reprocess(
    token: TokenOpt,
    session: Annotated[
        list[int] | None, typer.Option("--session", help="A session id (repeatable).")
    ] = None,
    trial: Annotated[
        list[int] | None, typer.Option("--trial", help="A trial id (repeatable).")
    ] = None,
    since: Annotated[
        str | None, typer.Option("--since", help="Trials created at/after (ISO date).")
    ] = None,
    until: Annotated[
        str | None, typer.Option("--until", help="Trials created before (ISO date).")
    ] = None,
    enhancer_was: Annotated[
        str | None, typer.Option("--enhancer-was", help="Trials with a run made with it.")
    ] = None,
    enhancer: Annotated[
        str | None, typer.Option("--enhancer", help="Enhancer for the new runs.")
    ] = None,
    cutoff_hz: Annotated[
        float | None,
        typer.Option(
            "--cutoff-hz", help=help_text("filter.cutoff_hz", "Filter cutoff (Hz) for the new runs")
        ),
    ] = None,
    all_users: Annotated[
        bool, typer.Option("--all-users", help="Admins: match every user's trials.")
    ] = False,
    url: UrlOpt = DEFAULT_URL,
) -> None:
    """Queue a new run of every matching trial (criteria combine with AND)."""
    from services.client import Client

    flt, settings = build_request(
        sessions=session,
        trials=trial,
        since=since,
        until=until,
        enhancer_was=enhancer_was,
        enhancer=enhancer,
        cutoff_hz=cutoff_hz,
    )
    with Client(url, token) as api:
        batch = api.create_batch(flt, settings=settings, all_users=all_users)
    typer.echo(f"batch {batch['id']}: {_counts_line(batch)}")
    for skipped in batch.get("skipped", []):
        typer.echo(f"  skipped trial {skipped['trial_id']}: {skipped['reason']}")


@batch_app.command("show")
@friendly
@_api_errors
def show(
    batch_id: Annotated[int, typer.Argument(help="The batch id.", min=1)],
    token: TokenOpt,
    url: UrlOpt = DEFAULT_URL,
) -> None:
    """Print a batch's filter, settings and how many of its runs are in each status."""
    from services.client import Client

    with Client(url, token) as api:
        batch = api.batch(batch_id)
    typer.echo(f"batch {batch['id']}: {_counts_line(batch)}")
    typer.echo(f"  filter:   {batch['filter']}")
    typer.echo(f"  settings: {batch['settings']}")
    typer.echo(f"  created:  {batch['created_at']}")
