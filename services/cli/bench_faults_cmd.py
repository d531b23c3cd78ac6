"""`markerflow bench faults`: kill the embedded service's parts on purpose, measure recovery."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.errors import friendly

console = Console()
FAULTS = (
    "no_fault,worker_kill9,redis_worker_kill9,pool_child_kill9,api_kill_mid_upload,"
    "broker_restart,disk_full,hostile_inputs,big_bodies"
)


@friendly
def faults(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    only: Annotated[str, typer.Option(help=f"Comma-separated subset of: {FAULTS}.")] = "",
    workdir: Annotated[Path | None, typer.Option(help="Keep the stacks' files here.")] = None,
    redis_url: Annotated[
        str | None,
        typer.Option(
            help="Redis for redis_worker_kill9 (e.g. redis://127.0.0.1:6379/9; an empty "
            "database: serve's queues live there). Default: a private redis-server."
        ),
    ] = None,
) -> None:
    """Per fault (worker kill -9 with the embedded broker and with Redis, pool-child kill -9,
    API kill mid-upload, broker restart, disk full): seconds to recovery and runs
    lost/duplicated; the hostile-input corpus: cases and 5xx answers; and the server's memory
    growth while 192 MB bodies of each content type are refused. Starts its own
    `markerflow serve` stacks (a few minutes)."""
    from benchmarks.faults import run

    names = tuple(n.strip() for n in only.split(",") if n.strip())
    with tempfile.TemporaryDirectory(prefix="markerflow-faults-") as scratch:
        root = workdir or Path(scratch)
        with console.status("breaking a local markerflow serve on purpose"):
            result = run(root, names, redis_url)
    text = json.dumps(result, indent=2)
    console.print(text, markup=False, highlight=False, soft_wrap=True)
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(text + "\n")
        console.print(f"wrote {json_path}")
