"""Queues, task names, routes and time limits, from the steps' table (pipeline.run.steps).

Pose estimation runs on the `pose` queue (GPU workers in a server install); everything else on
`cpu`. The embedded install runs one worker that consumes both.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from kombu import Queue as KombuQueue

from pipeline.run.steps import STEPS, Step
from services.db.enums import StepName


class Queue(enum.StrEnum):
    POSE = "pose"
    CPU = "cpu"


def task_name(step: Step) -> str:
    return f"markerflow.{step.name}"


FINALIZE = "markerflow.finalize"

#: One task per step of pipeline.run.steps.STEPS (POSE = "markerflow.pose", ...), then FINALIZE.
TaskName = enum.StrEnum(
    "TaskName",
    [(s.name.upper(), task_name(s)) for s in STEPS] + [("FINALIZE", FINALIZE)],
    module=__name__,
)

#: Each step task's step.
STEP_OF: dict[TaskName, Step] = {TaskName(task_name(s)): s for s in STEPS}


@dataclass(frozen=True)
class TimeLimit:
    """`soft_s` raises SoftTimeLimitExceeded in the task (recorded as the step's failure);
    `hard_s` kills the process running it (code stuck in C++, e.g. an OpenSim tool)."""

    soft_s: int
    hard_s: int


QUEUE_OF: dict[TaskName, Queue] = {
    **{name: Queue(step.queue) for name, step in STEP_OF.items()},
    TaskName.FINALIZE: Queue.CPU,
}

TIME_LIMITS: dict[TaskName, TimeLimit] = {
    **{name: TimeLimit(step.soft_s, step.hard_s) for name, step in STEP_OF.items()},
    TaskName.FINALIZE: TimeLimit(soft_s=60, hard_s=120),
}

#: The RunSteps each task moves; triangulation also syncs the cameras and filters.
STEPS_OF: dict[TaskName, tuple[StepName, ...]] = {
    **{name: tuple(StepName(n) for n in step.recorded) for name, step in STEP_OF.items()},
    TaskName.FINALIZE: (),
}

#: An unacked message is redelivered after this long, so it must outlast the longest task.
VISIBILITY_MARGIN_S = 600


def default_visibility_timeout_s() -> int:
    return max(limit.hard_s for limit in TIME_LIMITS.values()) + VISIBILITY_MARGIN_S


def kombu_queues() -> tuple[KombuQueue, ...]:
    return tuple(KombuQueue(q.value, routing_key=q.value) for q in Queue)


def task_routes() -> dict[str, dict[str, Any]]:
    """Each markerflow task to its queue; Celery's own (chord_unlock with a database result
    backend) to `cpu`, which every worker consumes, so chords never wait on a queue nobody reads."""
    routes: dict[str, dict[str, Any]] = {
        name.value: {"queue": queue.value, "routing_key": queue.value}
        for name, queue in QUEUE_OF.items()
    }
    routes["celery.*"] = {"queue": Queue.CPU.value, "routing_key": Queue.CPU.value}
    return routes
