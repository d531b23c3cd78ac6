"""The worker's tasks, queues, limits, requirements, canvases and recorded steps all come from
pipeline.run.steps: each equals what the table says, and a step added to the table joins the
chain."""

from __future__ import annotations

import dataclasses
import inspect
import subprocess
import sys
from pathlib import Path

from pipeline.config import RunConfig
from pipeline.run import steps
from pipeline.run.steps import STEPS, Step
from services.db.enums import ArtifactKind, StepName, TrialKind
from services.settings import Settings
from services.worker import records, tasks
from services.worker.app import create_celery
from services.worker.orchestration import RunPlan, run_chain
from services.worker.queues import QUEUE_OF, STEPS_OF, TIME_LIMITS, Queue, TaskName, TimeLimit


def test_the_database_step_names_are_the_tables_recorded_steps() -> None:
    # A new recorded step needs a StepName (and its migration) too: this says so.
    assert [s.value for s in StepName] == list(steps.recorded_steps())


def test_every_written_file_is_an_artifact_kind() -> None:
    for step in STEPS:
        for f in step.writes:
            assert ArtifactKind(f.artifact), (step.name, f.name)


def test_task_names_queues_limits_and_moved_steps_are_the_tables() -> None:
    assert [t.value for t in TaskName] == [
        *(f"markerflow.{s.name}" for s in STEPS),
        "markerflow.finalize",
    ]
    for step in STEPS:
        name = TaskName(f"markerflow.{step.name}")
        assert QUEUE_OF[name] == Queue(step.queue)
        assert TIME_LIMITS[name] == TimeLimit(step.soft_s, step.hard_s)
        assert STEPS_OF[name] == tuple(StepName(n) for n in step.recorded)
    # The values the broker, the deployments and the tests rely on.
    assert QUEUE_OF[TaskName.POSE] == Queue.POSE and QUEUE_OF[TaskName.FINALIZE] == Queue.CPU
    assert {
        n.value.removeprefix("markerflow."): (t.soft_s, t.hard_s) for n, t in TIME_LIMITS.items()
    } == {
        "pose": (3300, 3600),
        "triangulation": (600, 660),
        "enhancement": (600, 660),
        "scaling": (600, 660),
        "ik": (1800, 1860),
        "uncertainty": (1800, 1860),
        "dynamics": (600, 720),
        "finalize": (60, 120),
    }
    assert STEPS_OF[TaskName.TRIANGULATION] == (
        StepName.SYNC,
        StepName.TRIANGULATION,
        StepName.FILTERING,
    )
    assert tasks.REQUIRES == {
        TaskName.ENHANCEMENT: (StepName.TRIANGULATION,),
        TaskName.SCALING: (StepName.ENHANCEMENT,),
        TaskName.IK: (StepName.ENHANCEMENT,),
        TaskName.UNCERTAINTY: (StepName.IK,),
        TaskName.DYNAMICS: (StepName.IK,),
    }


def test_one_task_per_step_with_its_signature(tmp_path: Path) -> None:
    app = create_celery(
        Settings(data_dir=tmp_path, environment="test", secret_key="test-signing-key-s24-abcdef")
    )
    for step in STEPS:
        task = app.tasks[f"markerflow.{step.name}"]
        assert isinstance(task, tasks.StepTask)
        params = list(inspect.signature(task.run).parameters)
        assert params == (["run_id", "camera"] if step.per_camera else ["run_id"])
    assert set(tasks.STEP_TASKS) == {s.name for s in STEPS}


def test_applicable_steps_are_the_tables() -> None:
    common = (
        StepName.POSE,
        StepName.SYNC,
        StepName.TRIANGULATION,
        StepName.FILTERING,
        StepName.ENHANCEMENT,
    )
    assert records.applicable_steps(TrialKind.STATIC, RunConfig()) == (*common, StepName.SCALING)
    after_ik = (StepName.IK, StepName.UNCERTAINTY)
    assert records.applicable_steps(TrialKind.DYNAMIC, RunConfig()) == (*common, *after_ik)
    scaled = records.applicable_steps(TrialKind.DYNAMIC, RunConfig(), scaled_itself=True)
    assert scaled == (*common, StepName.SCALING, *after_ik)


def _names(sig) -> list[str]:
    out: list[str] = []
    for s in getattr(sig, "tasks", None) or [sig]:
        out += _names(s) if hasattr(s, "tasks") else [s.task]
    if hasattr(sig, "body") and sig.body is not None:
        out += _names(sig.body)
    return out


def test_an_added_step_joins_the_chain(monkeypatch, tmp_path: Path) -> None:
    at = [s.name for s in STEPS].index("enhancement") + 1
    extra = Step(
        "check", lambda i: {}, reads=("markers.trc",), writes=(), requires=("enhancement",)
    )
    static_only = dataclasses.replace(extra, name="still_check", roles=frozenset({"static"}))
    monkeypatch.setattr(steps, "STEPS", (*STEPS[:at], extra, static_only, *STEPS[at:]))
    app = create_celery(
        Settings(data_dir=tmp_path, environment="test", secret_key="test-signing-key-s24-abcdef")
    )
    dynamic = _names(run_chain(app, RunPlan(7, 1, TrialKind.DYNAMIC, ("cam0",)), "f"))
    static = _names(run_chain(app, RunPlan(8, 1, TrialKind.STATIC, ("cam0",)), "g"))
    head = ["markerflow.pose", "markerflow.triangulation", "markerflow.enhancement"]
    tail = ["markerflow.ik", "markerflow.uncertainty", "markerflow.finalize"]
    assert dynamic == [*head, "markerflow.check", *tail]
    assert static == [
        *head,
        "markerflow.check",
        "markerflow.still_check",
        "markerflow.scaling",
        "markerflow.finalize",
    ]


def test_the_sender_loads_neither_opensim_nor_onnxruntime() -> None:
    code = (
        "import sys, services.worker.queues, services.worker.orchestration; "
        "heavy = ('opensim', 'onnxruntime', 'pipeline.run.process'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_a_run_sends_the_dynamics_task_only_when_its_config_turns_it_on(tmp_path: Path) -> None:
    """dynamics.mode off (the default, and every run stored before the step) sends the chain
    as it was, and finalize waits for no dynamics step; torque adds the task after IK's."""
    app = create_celery(
        Settings(data_dir=tmp_path, environment="test", secret_key="test-signing-key-s24-abcdef")
    )
    on = RunConfig.from_dict({"dynamics": {"mode": "torque"}})
    off = _names(run_chain(app, RunPlan(7, 1, TrialKind.DYNAMIC, ("cam0",)), "f"))
    with_dynamics = _names(
        run_chain(app, RunPlan(7, 1, TrialKind.DYNAMIC, ("cam0",), False, on), "f")
    )
    assert "markerflow.dynamics" not in off
    assert with_dynamics == [*off[:-1], "markerflow.dynamics", "markerflow.finalize"]
    assert StepName.DYNAMICS not in records.applicable_steps(TrialKind.DYNAMIC, RunConfig())
    assert records.applicable_steps(TrialKind.DYNAMIC, on)[-1] == StepName.DYNAMICS
    assert StepName.DYNAMICS not in records.applicable_steps(TrialKind.STATIC, on)
