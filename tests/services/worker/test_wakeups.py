"""The embedded broker's wake-ups, on a real worker polling at the default interval.

Each step of a run is a message the previous step's task puts. The worker must be woken for it:
by the put, or, when the put found its one prefetch slot still taken by the step that sent it,
by its own ack of that step. A message nothing woke it for is found by the next poll, up to
2 s later, and the transport logs it (services.worker.transport.POLLED): the test reads the
worker's log for that line rather than timing anything.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from services.db.engine import session_scope
from services.db.enums import RunStatus, TrialKind
from services.db.tables import Run
from services.worker.transport import POLLED
from tests.scratch_db import scratch_database
from tests.services.worker import scene
from tests.services.worker.conftest import WORKER_ENV, Stack, make_stack, start_stack, wait_runs

pytestmark = [
    pytest.mark.slow,
    # kombu's SQLAlchemy transport models use a loader SQLAlchemy 2.1 deprecates.
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]


@pytest.fixture(scope="module")
def default_polling(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    tmp = tmp_path_factory.mktemp("wakeups")
    with scratch_database("sqlite", directory=tmp) as url:
        settings, store = make_stack(tmp, url)
        env = {
            k: v
            for k, v in WORKER_ENV.items()
            if k != "MARKERFLOW_WORKER_SQLITE_POLLING_INTERVAL_S"
        }
        stack = start_stack(settings, store, tmp, env)
        try:
            yield stack
        finally:
            stack.worker.stop()


def _polled_lines(stack: Stack) -> list[str]:
    assert stack.worker.log_path is not None
    return [line for line in stack.worker.log_path.read_text().splitlines() if POLLED in line]


def test_every_step_of_a_run_is_woken_for_not_polled(default_polling: Stack) -> None:
    stack = default_polling
    for _ in range(2):  # twice: the worker waits on its socket between runs too
        ids = scene.make_session(
            stack.url, stack.store, stack.tmp, {"static": (TrialKind.STATIC, "static", None)}
        )
        run_id = ids.trials["static"].run_id
        stack.dispatcher.enqueue_run(run_id)  # pose x2, triangulation, enhancement, scaling,
        wait_runs(stack, [run_id])  # finalize: six messages, five of them put by the worker
        with session_scope(stack.url) as db:
            run = db.get_one(Run, run_id)
            assert run.status == RunStatus.DONE, (run.error_type, run.error_message)
    assert _polled_lines(stack) == []
