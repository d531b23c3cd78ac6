"""`markerflow bench service`: API latency, upload streaming and queue throughput, locally."""

from __future__ import annotations

from dataclasses import replace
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
    postgres: Annotated[
        str | None,
        typer.Option(
            help="Measure on a scratch database created (then dropped) on this PostgreSQL "
            "server, e.g. postgresql+psycopg://postgres@127.0.0.1:5432/postgres.",
        ),
    ] = None,
    reads_only: Annotated[
        bool, typer.Option(help="Only the read path: latency, GETs/s, open loop (no worker).")
    ] = False,
    api_cpus: Annotated[
        str | None, typer.Option(help="Pin the API to these CPUs (taskset list, e.g. 1).")
    ] = None,
    client_cpus: Annotated[
        str | None, typer.Option(help="Pin the load generator to these CPUs (e.g. 0).")
    ] = None,
    api_processes: Annotated[
        str, typer.Option(help="API process counts to measure the reads against, e.g. 1.")
    ] = "1,2",
) -> None:
    """GET latency at 50/200 clients, DB-backed GETs/s and 200 dashboards polling at 1 Hz
    (open loop), 1 GB upload MB/s and API peak RSS, queue overhead per trial and batch
    trials/min with 1 vs 2 worker processes, against a local stack."""
    from benchmarks.service import run, summary
    from benchmarks.service_reads import reads_summary, run_reads
    from benchmarks.service_stack import ServiceBenchConfig

    config = ServiceBenchConfig.quick_config() if quick else ServiceBenchConfig()
    config = replace(
        config,
        postgres_server=postgres,
        api_cpus=api_cpus,
        client_cpus=client_cpus,
        api_processes=tuple(int(n) for n in api_processes.split(",")),
    )
    with console.status("starting a local API and worker") as status:
        if reads_only:
            result = run_reads(config, progress=lambda msg: status.update(msg))
            text = "\n".join(reads_summary(result))
        else:
            result = run(config, progress=lambda msg: status.update(msg))
            text = summary(result)
    console.print(text, markup=False, highlight=False, soft_wrap=True)
    if json_path:
        from benchmarks.accuracy import write_json

        write_json(result, json_path)
        console.print(f"wrote {json_path}")
