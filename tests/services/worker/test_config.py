"""The Celery configuration, task table and canvases, checked without a worker."""

from __future__ import annotations

from pathlib import Path

import pytest
from celery import chord, group
from celery.canvas import _chain

from pipeline.errors import PipelineError
from services.db.enums import TrialKind
from services.settings import Settings
from services.worker import tasks
from services.worker.app import (
    SAFE_REDIS_TRANSPORT,
    SAFE_SQLA_TRANSPORT,
    WorkerSettings,
    celery_config,
    create_celery,
)
from services.worker.orchestration import RunPlan, canvases, run_chain, session_canvas
from services.worker.queues import (
    QUEUE_OF,
    TIME_LIMITS,
    Queue,
    TaskName,
    default_visibility_timeout_s,
    task_routes,
)


def _settings(tmp_path: Path, **kwargs) -> Settings:
    return Settings(
        data_dir=tmp_path, environment="test", secret_key="test-signing-key-s24-abcdef", **kwargs
    )


def test_long_task_configuration(tmp_path: Path) -> None:
    conf = celery_config(_settings(tmp_path), WorkerSettings())
    assert conf["task_acks_late"] is True
    assert conf["task_reject_on_worker_lost"] is True
    assert conf["worker_prefetch_multiplier"] == 1
    visibility = conf["broker_transport_options"]["visibility_timeout"]
    assert visibility == default_visibility_timeout_s()
    assert visibility > max(limit.hard_s for limit in TIME_LIMITS.values())
    assert conf["result_backend"].startswith("db+sqlite:///")


def test_embedded_broker_is_the_crash_safe_sqlite_transport(tmp_path: Path) -> None:
    conf = celery_config(_settings(tmp_path), WorkerSettings(visibility_timeout_s=7))
    assert conf["broker_transport"] == SAFE_SQLA_TRANSPORT
    assert conf["broker_url"] == f"sqlite:///{tmp_path.resolve() / 'broker.db'}"
    assert conf["broker_transport_options"]["visibility_timeout"] == 7


def test_redis_when_configured(tmp_path: Path) -> None:
    url = "redis://127.0.0.1:6379/15"
    conf = celery_config(_settings(tmp_path, redis_url=url), WorkerSettings())
    assert conf["broker_url"] == url and conf["result_backend"] == url
    assert conf["broker_transport"] == SAFE_REDIS_TRANSPORT
    assert conf["broker_transport_options"]["unacked_restore_throttle"] == 1


def test_every_task_is_routed_to_its_queue() -> None:
    routes = task_routes()
    assert {n: r["queue"] for n, r in routes.items() if n.startswith("markerflow.")} == {
        n.value: q.value for n, q in QUEUE_OF.items()
    }
    assert routes[TaskName.POSE.value]["queue"] == Queue.POSE == "pose"
    assert routes["celery.*"]["queue"] == Queue.CPU  # chord_unlock
    assert set(QUEUE_OF) == set(TaskName) == set(TIME_LIMITS)


def test_tasks_carry_their_names_limits_and_retry_policy(tmp_path: Path) -> None:
    app = create_celery(_settings(tmp_path))
    for name in TaskName:
        task = app.tasks[name.value]
        limits = TIME_LIMITS[name]
        assert (task.soft_time_limit, task.time_limit) == (limits.soft_s, limits.hard_s)
        assert task.acks_late and task.reject_on_worker_lost
        assert task.max_retries == tasks.MAX_RETRIES and task.retry_backoff
        assert not issubclass(PipelineError, task.autoretry_for)
    assert TIME_LIMITS[TaskName.POSE].hard_s == max(t.hard_s for t in TIME_LIMITS.values())


@pytest.mark.parametrize(
    ("exc", "expected"),
    [
        (PipelineError("cam1: the subject barely moves"), "cam1: the subject barely moves"),
        (tasks.SoftTimeLimitExceeded(), "ran longer than its 1800 s limit"),
        (tasks.TimeLimitExceeded(1860), "hard 1860 s limit"),
        (OSError("disk full"), "gave up after 5 retries: OSError: disk full"),
        (KeyError("x"), "internal error (KeyError"),
    ],
)
def test_failure_messages(exc: BaseException, expected: str) -> None:
    assert expected in tasks.failure_message(TaskName.IK, exc)


def _names(sig) -> list:
    """A canvas as nested lists: a chain or chord body flattened in order, a group (or chord
    header) as one list, a task as (name, *args)."""
    if isinstance(sig, chord):
        return [[_leaf(s) for s in sig.tasks], *_names(sig.body)]
    if isinstance(sig, _chain):
        out: list = []
        for s in sig.tasks:
            out += _names(s) if isinstance(s, _chain | chord) else [_item(s)]
        return out
    return [_item(sig)]


def _item(sig):
    if isinstance(sig, group):
        return [_names(s) for s in sig.tasks]
    return _leaf(sig)


def _leaf(sig) -> tuple:
    return (sig.task, *sig.args)


def _signatures(sig):
    if isinstance(sig, chord):
        yield from sig.tasks
        yield from _signatures(sig.body)
    elif isinstance(sig, _chain | group):
        for s in sig.tasks:
            yield from _signatures(s)
    else:
        yield sig


def test_a_trial_is_one_chain(tmp_path: Path) -> None:
    app = create_celery(_settings(tmp_path, redis_url="redis://127.0.0.1:6379/11"))
    sig = run_chain(app, RunPlan(7, 1, TrialKind.DYNAMIC, ("cam0", "cam1")), "final-7")
    assert _names(sig) == [
        [("markerflow.pose", 7, "cam0"), ("markerflow.pose", 7, "cam1")],
        ("markerflow.triangulation", 7),
        ("markerflow.enhancement", 7),
        ("markerflow.ik", 7),
        ("markerflow.uncertainty", 7),
        ("markerflow.finalize", 7),
    ]
    leaves = list(_signatures(sig))
    assert leaves[-1].options["task_id"] == "final-7"
    assert all(s.immutable for s in leaves)
    static = run_chain(app, RunPlan(8, 1, TrialKind.STATIC, ("cam0", "cam1")), "final-8")
    assert _names(static)[3] == ("markerflow.scaling", 8)
    # No static trial in the session: the dynamic run scales on its own, then runs IK.
    alone = run_chain(app, RunPlan(9, 2, TrialKind.DYNAMIC, ("cam0",), True), "final-9")
    assert _names(alone)[3:] == [
        ("markerflow.scaling", 9),
        ("markerflow.ik", 9),
        ("markerflow.uncertainty", 9),
        ("markerflow.finalize", 9),
    ]


def test_without_a_native_chord_join_the_poses_are_chained(tmp_path: Path) -> None:
    app = create_celery(_settings(tmp_path))  # embedded: SQLite results, chord_unlock polls
    assert not app.backend.supports_native_join
    sig = run_chain(app, RunPlan(7, 1, TrialKind.DYNAMIC, ("cam0", "cam1")), "final-7")
    assert isinstance(sig, _chain) and not any(isinstance(t, group | chord) for t in sig.tasks)
    assert _names(sig)[:3] == [
        ("markerflow.pose", 7, "cam0"),
        ("markerflow.pose", 7, "cam1"),
        ("markerflow.triangulation", 7),
    ]


def test_a_session_runs_its_static_trial_first(tmp_path: Path) -> None:
    app = create_celery(_settings(tmp_path, redis_url="redis://127.0.0.1:6379/11"))
    static = RunPlan(1, 1, TrialKind.STATIC, ("cam0", "cam1"))
    dynamic = [
        RunPlan(2, 1, TrialKind.DYNAMIC, ("cam0", "cam1")),
        RunPlan(3, 1, TrialKind.DYNAMIC, ("cam0", "cam1")),
    ]
    sig = session_canvas(app, static, dynamic, {1: "a", 2: "b", 3: "c"})
    names = _names(sig)
    assert names[:5] == [
        [("markerflow.pose", 1, "cam0"), ("markerflow.pose", 1, "cam1")],
        ("markerflow.triangulation", 1),
        ("markerflow.enhancement", 1),
        ("markerflow.scaling", 1),
        ("markerflow.finalize", 1),
    ]
    dependents = names[5]  # then a group of the dynamic trials' chains
    assert [d[3] for d in dependents] == [("markerflow.ik", 2), ("markerflow.ik", 3)]

    other = RunPlan(4, 2, TrialKind.DYNAMIC, ("cam0", "cam1"))
    planned = canvases(app, [static, *dynamic, other])
    assert [sorted(c.task_ids) for c in planned] == [[1, 2, 3], [4]]
