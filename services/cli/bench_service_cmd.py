"""`markerflow bench service`: API latency, upload streaming and queue throughput, locally."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from services.cli.errors import friendly

console = Console()


@friendly
def service(
    json_path: Annotated[Path | None, typer.Option("--json", help="Write results here.")] = None,
    quick: Annotated[
        bool, typer.Option(help="Fewer requests and trials, a 200 MB upload (< 4 min).")
    ] = False,
) -> None:
    """GET latency at 50/200 clients, 1 GB upload MB/s and API peak RSS, queue overhead per
    trial and batch trials/min with 1 vs 2 worker processes, against a local stack."""
    from benchmarks.service import run, summary
    from benchmarks.service_stack import ServiceBenchConfig

    config = ServiceBenchConfig.quick_config() if quick else ServiceBenchConfig()
    with console.status("starting a local API and worker") as status:
        result = run(config, progress=lambda msg: status.update(msg))
    console.print(summary(result), markup=False, highlight=False, soft_wrap=True)
    if json_path:
        from benchmarks.accuracy import write_json

        write_json(result, json_path)
        console.print(f"wrote {json_path}")
