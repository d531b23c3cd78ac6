"""Browser tests of the dashboard: the whole embedded stack (API, Celery worker, SQLite database
and broker) in a subprocess on a scratch database, driven with Playwright through Debian's
Chromium. Screenshots go to tests/artifacts/dashboard/.

These tests skip, saying why, when Chromium, Playwright or the built dashboard is missing.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from pipeline.synthetic.sessions import SessionConfig, SyntheticSession, write_session
from services.dashboard.mount import STATIC_DIR
from services.db import accounts
from services.db.engine import session_scope
from services.db.migrate import upgrade_head
from services.processes import free_port
from tests.scratch_db import scratch_database

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "tests" / "artifacts" / "dashboard"
CHROMIUM = Path(os.environ.get("MARKERFLOW_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = {"width": 1280, "height": 800}
SECRET = "dashboard-browser-tests-secret"
SERVER_START_S = 90.0
SERVER_STOP_S = 40.0

#: The stack the tests talk to. Once `markerflow serve` mounts the dashboard and can run the
#: synthetic sessions' stub detector itself, this becomes the one-line switch:
SERVE_COMMAND = [str(Path(sys.executable).with_name("markerflow")), "serve"]


@dataclass(frozen=True)
class Stack:
    url: str
    token: str
    database_url: str
    data_dir: Path
    log: Path

    def api(self) -> httpx.Client:
        """An API client authenticated as the test user."""
        return httpx.Client(
            base_url=f"{self.url}/api/v1",
            headers={"Authorization": f"Bearer {self.token}"},
            timeout=60.0,
        )

    def log_tail(self, chars: int = 6000) -> str:
        text = self.log.read_text(errors="replace") if self.log.exists() else ""
        lines = [line for line in text.splitlines() if ".vtp" not in line]
        return "\n".join(lines)[-chars:]


def _missing_prerequisite() -> str | None:
    if not CHROMIUM.is_file():
        return f"{CHROMIUM} is missing (apt-get install -y chromium)"
    try:
        import playwright  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install playwright)"
    if not (STATIC_DIR / "index.html").is_file():
        return "the dashboard is not built (npm ci && npm run build in services/dashboard/web)"
    return None


def _stop(proc: subprocess.Popen[bytes], data_dir: Path) -> None:
    """Ctrl-C for serve (it stops its worker); SIGKILL for both if that takes too long."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=SERVER_STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    pidfile = data_dir / "worker.pid"
    try:
        worker_pid = int(pidfile.read_text().strip())
    except (FileNotFoundError, ValueError):
        return
    try:
        os.killpg(worker_pid, signal.SIGKILL)  # the worker runs in its own process group
    except (ProcessLookupError, PermissionError):
        pass


@pytest.fixture(scope="session")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    missing = _missing_prerequisite()
    if missing:
        pytest.skip(missing)
    tmp = tmp_path_factory.mktemp("dashboard-stack")
    data_dir = tmp / "data"
    with scratch_database("sqlite", directory=tmp) as database_url:
        upgrade_head(database_url)
        with session_scope(database_url) as db:
            _, issued = accounts.create_user_with_token(
                db, email="browser@example.org", token_name="browser tests"
            )
            token = issued.plaintext
        # The models stay where this checkout finds them (MARKERFLOW_MODELS_DIR, if set).
        kept = ("MARKERFLOW_MODELS_DIR",)
        env = {k: v for k, v in os.environ.items() if not k.startswith("MARKERFLOW_") or k in kept}
        env.update(
            MARKERFLOW_ENVIRONMENT="test",
            MARKERFLOW_SECRET_KEY=SECRET,
            MARKERFLOW_DATA_DIR=str(data_dir),
            MARKERFLOW_DATABASE_URL=database_url,
            MARKERFLOW_WORKER_STATIC_WAIT_S="1",
            # The synthetic sessions' colored-disk videos are read by the stub detector.
            MARKERFLOW_DEFAULT_POSE="stub",
        )
        port = free_port()
        log = tmp / "serve.log"
        with log.open("ab") as out:
            proc = subprocess.Popen(
                [*SERVE_COMMAND, "--host", "127.0.0.1", "--port", str(port)],
                cwd=REPO,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        stack = Stack(f"http://127.0.0.1:{port}", token, database_url, data_dir, log)
        try:
            _wait_healthy(stack, proc)
            yield stack
        finally:
            _stop(proc, data_dir)


def _wait_healthy(stack: Stack, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + SERVER_START_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the stack exited with code {proc.returncode}:\n{stack.log_tail()}")
        try:
            if httpx.get(f"{stack.url}/api/v1/health", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    pytest.fail(f"the stack did not answer within {SERVER_START_S} s:\n{stack.log_tail()}")


@pytest.fixture(scope="session")
def synthetic_session(tmp_path_factory: pytest.TempPathFactory) -> SyntheticSession:
    """Two 2 s trials (static, squat) seen by two cameras at 960x540 (at 640x360 the 3 px
    foot disks hide each other for half the squat, and IK rightly skips those frames)."""
    root = tmp_path_factory.mktemp("synthetic") / "session"
    config = SessionConfig(
        motions=("static", "squat"), seed=0, duration_s=2.0, resolution=(960, 540)
    )
    return write_session(root, config)


@pytest.fixture(scope="session")
def browser(stack: Stack) -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def page(browser: object, stack: Stack) -> Iterator[object]:
    """A fresh tab (its own sessionStorage) at 1280x800, recording script and console errors."""
    context = browser.new_context(  # type: ignore[attr-defined]
        base_url=stack.url, viewport=VIEWPORT, accept_downloads=True
    )
    tab = context.new_page()
    errors: list[str] = []

    def on_console(message: Any) -> None:
        if message.type == "error":
            errors.append(f"console error: {message.text}")

    tab.on("pageerror", lambda exc: errors.append(f"page error: {exc}"))
    tab.on("console", on_console)
    tab.errors = errors  # read by tests through script_errors()
    try:
        yield tab
    finally:
        context.close()


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """tests/artifacts/dashboard/, emptied once per test session."""
    shutil.rmtree(ARTIFACTS, ignore_errors=True)
    ARTIFACTS.mkdir(parents=True)
    return ARTIFACTS
