"""A run's canvas, and a session's: the steps of `pipeline.run.steps` for the run's trial, in order.

One trial::

    chain(group(pose(run, cam) for each camera), triangulation, enhancement,
          scaling | ik, finalize)

(Celery turns the leading group into a chord: triangulation starts once every camera's pose
task has.) Where the result backend cannot join a chord natively (the embedded SQLite one),
Celery would poll for the join every second with a `celery.chord_unlock` task, which takes the
embedded worker's only process; there the pose tasks are chained one after another instead.
A session whose static and dynamic runs are queued together::

    chain(static_chain, group(dynamic_chain, ...))

so the dynamic trials' IK finds the static trial's scaled model. A dynamic run queued on its
own uses the static trial's current run's model; its IK waits while that run is still queued or
running, and fails ("process the static trial first") when it failed or was never processed.

A dynamic run in a session with no static trial scales on its own standing frames (as
`markerflow process` does, via `pipeline.opensim.scaling_source`)::

    chain(group(pose...), triangulation, enhancement, scaling, ik, finalize)

Signatures are built by task name and immutable (each task re-reads what it needs), so the
sender never imports the tasks module, nor OpenSim.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field

from celery import Celery, chain, group
from celery.canvas import Signature
from kombu.utils.uuid import uuid
from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession

from pipeline.config import RunConfig, select_cameras
from pipeline.errors import ConfigError
from pipeline.run.steps import role, steps_for
from services.db.enums import TrialKind
from services.db.errors import NotFoundError
from services.db.tables import CaptureSession, Run, Trial
from services.worker.queues import FINALIZE, task_name


@dataclass(frozen=True)
class RunPlan:
    run_id: int
    session_id: int
    kind: TrialKind
    cameras: tuple[str, ...]
    #: a dynamic run whose session has no static trial: it scales on its own markers
    scales_itself: bool = False
    #: its stored config (which steps it has: pipeline.run.steps.Step.enabled)
    config: RunConfig = field(default_factory=RunConfig)


@dataclass(frozen=True)
class Canvas:
    """What to send, and each of its runs' finalize task id (done when the run is)."""

    signature: Signature
    task_ids: dict[int, str]


def plan_run(db: DbSession, run_id: int) -> RunPlan:
    """The run's trial kind and cameras (its settings', else the calibration's, in order)."""
    run = db.get(Run, run_id)
    if run is None:
        raise NotFoundError("run", run_id)
    trial = db.get_one(Trial, run.trial_id)
    capture = db.get_one(CaptureSession, trial.session_id)
    calibrated = [str(c["name"]) for c in (capture.calibration or {}).get("cameras", [])]
    config = RunConfig.from_dict(run.settings)
    wanted = config.selection.cameras
    try:
        cameras = select_cameras(calibrated, wanted)
    except ConfigError:  # left as stored: the pose task fails the run saying why
        cameras = wanted or tuple(calibrated)
    static = db.scalar(
        select(Trial.id).where(Trial.session_id == capture.id, Trial.kind == TrialKind.STATIC)
    )
    scales_itself = trial.kind == TrialKind.DYNAMIC and static is None
    return RunPlan(run.id, capture.id, trial.kind, tuple(cameras), scales_itself, config)


def _task(app: Celery, name: str, *args: object) -> Signature:
    return app.signature(name, args=args, immutable=True)


def run_chain(app: Celery, plan: RunPlan, finalize_id: str) -> Signature:
    """The run's steps (pipeline.run.steps, for its trial's role) then finalize."""
    parts: list[Signature] = []
    for step in steps_for(role(plan.kind.value, plan.scales_itself), plan.config):
        if not step.per_camera:
            parts.append(_task(app, task_name(step), plan.run_id))
            continue
        each = [_task(app, task_name(step), plan.run_id, c) for c in plan.cameras]
        if each and app.backend.supports_native_join:
            parts.append(group(each))
        else:  # none: no calibration, which the next step reports
            parts += each
    parts.append(_task(app, FINALIZE, plan.run_id).set(task_id=finalize_id))
    return chain(*parts)


def session_canvas(
    app: Celery, static: RunPlan, dynamic: Sequence[RunPlan], ids: dict[int, str]
) -> Signature:
    dependents = [run_chain(app, p, ids[p.run_id]) for p in dynamic]
    return chain(run_chain(app, static, ids[static.run_id]), group(dependents))


def canvases(app: Celery, plans: Sequence[RunPlan]) -> list[Canvas]:
    """One canvas per session that has its static run among `plans` together with dynamic
    ones; one per run otherwise."""
    ids = {p.run_id: uuid() for p in plans}
    by_session: dict[int, list[RunPlan]] = defaultdict(list)
    for plan in plans:
        by_session[plan.session_id].append(plan)
    out: list[Canvas] = []
    for members in by_session.values():
        statics = [p for p in members if p.kind == TrialKind.STATIC]
        dynamic = [p for p in members if p.kind == TrialKind.DYNAMIC]
        if len(statics) == 1 and dynamic:
            runs = [statics[0], *dynamic]
            sig = session_canvas(app, statics[0], dynamic, ids)
            out.append(Canvas(sig, {p.run_id: ids[p.run_id] for p in runs}))
            continue
        out += [
            Canvas(run_chain(app, p, ids[p.run_id]), {p.run_id: ids[p.run_id]}) for p in members
        ]
    return out
