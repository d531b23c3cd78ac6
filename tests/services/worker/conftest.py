"""Worker tests run real `celery worker` subprocesses (no eager mode) on scratch databases,
with the embedded SQLite broker or a Redis, and poll the database for the outcome."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from sqlalchemy import select

from services.db.engine import session_scope
from services.db.enums import RunStatus
from services.db.migrate import upgrade_head
from services.db.tables import Artifact, Run
from services.settings import Settings
from services.storage import LocalArtifactStore
from services.worker.celery_dispatcher import CeleryDispatcher
from services.worker.embedded import WorkerProcess
from tests.scratch_db import Backend, scratch_database

SECRET = "worker-tests-secret-value"
#: Short, so a task of a killed worker comes back within seconds (tasks here take < 10 s).
VISIBILITY_TIMEOUT_S = 4
WORKER_ENV = {
    "MARKERFLOW_SECRET_KEY": SECRET,
    "MARKERFLOW_WORKER_VISIBILITY_TIMEOUT_S": str(VISIBILITY_TIMEOUT_S),
    "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
    "MARKERFLOW_WORKER_SQLITE_POLLING_INTERVAL_S": "0.1",
}
FINISHED = (RunStatus.DONE, RunStatus.FAILED)


@dataclass
class Stack:
    """A migrated database, a store, a dispatcher and a running worker sharing settings."""

    settings: Settings
    store: LocalArtifactStore
    dispatcher: CeleryDispatcher
    worker: WorkerProcess
    tmp: Path

    @property
    def url(self) -> str:
        return self.settings.database_url

    def restart_worker(self) -> None:
        self.worker = WorkerProcess(
            self.settings, log_path=self.worker.log_path, env=WORKER_ENV
        ).start()
        self.worker.wait_ready()


def wait_for(
    check: Callable[[], bool], timeout_s: float, what: str, worker: WorkerProcess | None = None
) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.2)
    tail = ""
    if worker is not None and worker.log_path is not None:
        lines = worker.log_path.read_text(errors="replace").splitlines()
        tail = "\n".join(line for line in lines if "vtp" not in line)[-4000:]
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}\n{tail}")


def runs_finished(url: str, run_ids: list[int]) -> bool:
    with session_scope(url) as db:
        return all(db.get_one(Run, r).status in FINISHED for r in run_ids)


def wait_runs(stack: Stack, run_ids: list[int], timeout_s: float = 180.0) -> None:
    wait_for(lambda: runs_finished(stack.url, run_ids), timeout_s, f"runs {run_ids}", stack.worker)


def artifact_rows(url: str, run_id: int) -> list[tuple[int, str, str, int, str]]:
    with session_scope(url) as db:
        rows = db.scalars(select(Artifact).where(Artifact.run_id == run_id).order_by(Artifact.id))
        return [(a.id, a.kind.value, a.storage_key, a.size_bytes, a.sha256) for a in rows]


def make_stack(
    tmp: Path, database_url: str, *, redis_url: str | None = None
) -> tuple[Settings, LocalArtifactStore]:
    settings = Settings(
        data_dir=tmp / "data",
        database_url=database_url,
        redis_url=redis_url,
        environment="test",
        secret_key=SECRET,
    )
    settings.ensure_dirs()
    upgrade_head(settings.database_url)
    return settings, LocalArtifactStore.from_settings(settings)


def start_stack(
    settings: Settings, store: LocalArtifactStore, tmp: Path, env: dict[str, str] | None = None
) -> Stack:
    worker = WorkerProcess(settings, log_path=tmp / "worker.log", env=env or WORKER_ENV).start()
    worker.wait_ready()
    return Stack(settings, store, CeleryDispatcher(settings=settings), worker, tmp)


@pytest.fixture(scope="module")
def sqlite_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    """The embedded install: SQLite database, SQLite broker and results, one worker."""
    tmp = tmp_path_factory.mktemp("embedded")
    backend: Backend = "sqlite"
    with scratch_database(backend, directory=tmp) as url:
        settings, store = make_stack(tmp, url)
        stack = start_stack(settings, store, tmp)
        try:
            yield stack
        finally:
            stack.worker.stop()
