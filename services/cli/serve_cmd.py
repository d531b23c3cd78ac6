"""`markerflow serve`: the REST API and a worker on this machine, no servers needed."""

from __future__ import annotations

from typing import Annotated

import typer

from services.cli.errors import friendly, stderr


@friendly
def serve(
    host: Annotated[str, typer.Option(help="Address the API listens on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="Port the API listens on.", min=1, max=65535)] = 8000,
    forwarded_allow_ips: Annotated[
        str,
        typer.Option(
            help="Reverse proxies whose X-Forwarded-For is believed (comma-separated addresses "
            "or networks; '*' for any). Default: none, so each client is its socket's address."
        ),
    ] = "",
) -> None:
    """Migrate the database, start one Celery worker, and serve the API until Ctrl-C.

    Everything lives in MARKERFLOW_DATA_DIR (default ./.markerflow): the SQLite database, the
    SQLite broker and result files, and the artifacts (MARKERFLOW_ARTIFACTS_DIR moves those).
    MARKERFLOW_DATABASE_URL points at PostgreSQL instead; MARKERFLOW_REDIS_URL makes Redis the
    broker and result backend. MARKERFLOW_SECRET_KEY should be a long random value.
    MARKERFLOW_WORKER_VISIBILITY_TIMEOUT_S: seconds before a task of a worker that died is run
    again (default: the longest task limit plus 10 minutes; the embedded broker also redelivers
    them when serve starts).
    """
    from services.composition import serve as run_embedded
    from services.worker.embedded import EmbeddedError

    try:
        run_embedded(host, port, forwarded_allow_ips=forwarded_allow_ips)
    except EmbeddedError as exc:
        stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=1) from None
