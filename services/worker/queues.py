"""Queues, task names, routes and time limits: the one table every other worker module reads.

Pose estimation runs on the `pose` queue (GPU workers in a server install); everything else on
`cpu`. The embedded install runs one worker that consumes both.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from kombu import Queue as KombuQueue

from services.db.enums import StepName


class Queue(enum.StrEnum):
    POSE = "pose"
    CPU = "cpu"


class TaskName(enum.StrEnum):
    POSE = "markerflow.pose"
    TRIANGULATION = "markerflow.triangulation"
    ENHANCEMENT = "markerflow.enhancement"
    SCALING = "markerflow.scaling"
    IK = "markerflow.ik"
    FINALIZE = "markerflow.finalize"


@dataclass(frozen=True)
class TimeLimit:
    """`soft_s` raises SoftTimeLimitExceeded in the task (recorded as the step's failure);
    `hard_s` kills the process running it (code stuck in C++, e.g. an OpenSim tool)."""

    soft_s: int
    hard_s: int


QUEUE_OF: dict[TaskName, Queue] = {
    TaskName.POSE: Queue.POSE,
    TaskName.TRIANGULATION: Queue.CPU,
    TaskName.ENHANCEMENT: Queue.CPU,
    TaskName.SCALING: Queue.CPU,
    TaskName.IK: Queue.CPU,
    TaskName.FINALIZE: Queue.CPU,
}

# Pose is the longest step: one ONNX pass per video frame (18,000 frames for 10 min at 30 fps).
TIME_LIMITS: dict[TaskName, TimeLimit] = {
    TaskName.POSE: TimeLimit(soft_s=3300, hard_s=3600),
    TaskName.TRIANGULATION: TimeLimit(soft_s=600, hard_s=660),
    TaskName.ENHANCEMENT: TimeLimit(soft_s=600, hard_s=660),
    TaskName.SCALING: TimeLimit(soft_s=600, hard_s=660),
    TaskName.IK: TimeLimit(soft_s=1800, hard_s=1860),
    TaskName.FINALIZE: TimeLimit(soft_s=60, hard_s=120),
}

#: The RunSteps each task moves; triangulation also syncs the cameras and filters.
STEPS_OF: dict[TaskName, tuple[StepName, ...]] = {
    TaskName.POSE: (StepName.POSE,),
    TaskName.TRIANGULATION: (StepName.SYNC, StepName.TRIANGULATION, StepName.FILTERING),
    TaskName.ENHANCEMENT: (StepName.ENHANCEMENT,),
    TaskName.SCALING: (StepName.SCALING,),
    TaskName.IK: (StepName.IK,),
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
