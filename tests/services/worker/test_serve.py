"""`markerflow serve` end to end: migrate, start the worker, answer HTTP, stop both on Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from pipeline.parallel import pid_alive
from services.processes import free_port
from tests.services.worker.conftest import SECRET, wait_for

pytestmark = pytest.mark.slow

SERVE = "import typer; from services.cli.serve_cmd import serve; typer.run(serve)"


def _healthy(url: str) -> bool:
    try:
        return httpx.get(url, timeout=1.0).status_code == 200
    except httpx.HTTPError:
        return False


def test_serve_runs_the_api_and_a_worker_and_stops_both(tmp_path: Path) -> None:
    port = free_port()
    env = {
        **os.environ,
        "MARKERFLOW_DATA_DIR": str(tmp_path / "data"),
        "MARKERFLOW_ENVIRONMENT": "test",
        "MARKERFLOW_SECRET_KEY": SECRET,
    }
    env.pop("MARKERFLOW_REDIS_URL", None)
    env.pop("MARKERFLOW_DATABASE_URL", None)
    log = open(tmp_path / "serve.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-c", SERVE, "--port", str(port)], env=env, stdout=log, stderr=log
    )
    pidfile = tmp_path / "data" / "worker.pid"
    try:
        wait_for(lambda: _healthy(f"http://127.0.0.1:{port}/api/v1/health"), 60, "the API")
        wait_for(pidfile.is_file, 30, "the worker's pidfile")
        worker_pid = int(pidfile.read_text())
        assert pid_alive(worker_pid)
        assert (tmp_path / "data" / "markerflow.db").is_file()  # migrated

        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=40) == 0, (tmp_path / "serve.log").read_text()[-3000:]
        deadline = time.monotonic() + 10
        while pid_alive(worker_pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not pid_alive(worker_pid)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
