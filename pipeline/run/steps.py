"""The steps of processing a trial, in order: the one table the rest derives from.

`pipeline.run.process` builds a trial's plan and a session's order from it; the worker builds its
Celery tasks, queues, time limits, canvases and RunStep bookkeeping from it; the database's
``StepName`` is checked against it (tests/pipeline/run/test_steps.py). Adding a step is one `Step`
in `STEPS` plus its function.

Plain data only, and nothing heavy imported: the API reads this table to route tasks, and must
not load OpenSim or onnxruntime (the step functions are imported when a step runs).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Literal

from pipeline.outputs import trial_dir

if TYPE_CHECKING:
    from pipeline.config import RunConfig
    from pipeline.session import Session, TrialSpec

#: What a trial is to the steps: its kind, and "self_scaling" for a dynamic trial in a session
#: with no static trial (it scales on its own stillest window before its IK).
Role = Literal["static", "dynamic", "self_scaling"]
ROLES: tuple[Role, ...] = ("static", "dynamic", "self_scaling")


def role(kind: str, scales_itself: bool = False) -> Role:
    if kind == "static":
        return "static"
    return "self_scaling" if scales_itself else "dynamic"


@dataclass(frozen=True)
class StepInputs:
    """What every step function gets."""

    session: Session
    trial: TrialSpec
    out: Path
    config: RunConfig
    #: the camera of a per-camera step
    camera: str | None = None
    #: the scaled model for IK (None: this output's ``model/scaled_lstm.osim``)
    model: Path | None = None
    #: with no static trial, the ``(trial name, markers.trc)`` the session scales on (None:
    #: those of the session's trials in ``out``, as `process_session` lays them out)
    scaling_trials: tuple[tuple[str, Path], ...] | None = None


@dataclass(frozen=True)
class File:
    """A file a step writes, stored as an artifact of kind ``artifact`` (an ArtifactKind value).
    ``name`` is relative to the trial's output folder (``{camera}``: the step's camera), or to
    the session's output folder when ``shared``."""

    name: str
    artifact: str
    shared: bool = False

    def path(self, out: Path, trial: TrialSpec, camera: str | None = None) -> Path:
        base = out if self.shared else trial_dir(out, trial)
        return base / self.name.format(camera=camera)


def _always(_config: RunConfig) -> bool:
    return True


@dataclass(frozen=True)
class Step:
    name: str
    run: Callable[[StepInputs], dict[str, Any]]
    #: what it reads (documentation: names as in `File`)
    reads: tuple[str, ...]
    writes: tuple[File, ...]
    #: earlier steps that must be done before it starts
    requires: tuple[str, ...] = ()
    #: one task per camera (a report entry ``<name>:<camera>``)
    per_camera: bool = False
    #: the worker queue: "pose" (GPU workers in a server install) or "cpu"
    queue: Literal["pose", "cpu"] = "cpu"
    #: the soft limit stops the step (recorded as its failure); the hard one kills its process
    soft_s: int = 600
    hard_s: int = 660
    roles: frozenset[Role] = frozenset(ROLES)
    #: the recorded steps (RunStep names) it moves; empty: just its own name
    substeps: tuple[str, ...] = ()
    #: with no static trial, it works on all the session's dynamic trials: `process_session`
    #: runs it once for them, the worker in each run, on the same inputs
    #: (StepInputs.scaling_trials)
    per_session: bool = False
    #: it takes the scaled model (the static trial's, or the run's own): StepInputs.model
    needs_model: bool = False
    #: whether a run with this config has the step at all (a step a setting turns off is
    #: left out of the plan, the run's steps and its report, so the run is as without it)
    enabled: Callable[[RunConfig], bool] = _always

    @property
    def recorded(self) -> tuple[str, ...]:
        return self.substeps or (self.name,)

    @property
    def main(self) -> str:
        """The recorded step its artifacts belong to and its time goes to."""
        return self.recorded[len(self.recorded) // 2]


def _process() -> ModuleType:
    from pipeline.run import process  # here, not on top: it loads OpenSim and onnxruntime

    return process


def _pose(i: StepInputs) -> dict[str, Any]:
    assert i.camera is not None
    from pipeline.run.pose_step import step_pose

    return step_pose(i.session, i.trial, i.camera, i.out, i.config)


def _triangulation(i: StepInputs) -> dict[str, Any]:
    return _process().step_triangulation(i.session, i.trial, i.out, i.config)


def _enhancement(i: StepInputs) -> dict[str, Any]:
    return _process().step_enhancement(i.session, i.trial, i.out, i.config)


def _scaling(i: StepInputs) -> dict[str, Any]:
    return _process().step_scaling(i.session, i.out, i.config, i.scaling_trials)


def _ik(i: StepInputs) -> dict[str, Any]:
    return _process().step_ik(
        i.session, i.trial, i.out, model=i.model, ik_workers=i.config.ik_workers, config=i.config
    )


def _uncertainty(i: StepInputs) -> dict[str, Any]:
    from pipeline.uncertainty.step import step_uncertainty

    return step_uncertainty(i.session, i.trial, i.out, i.config, i.model)


def _dynamics(i: StepInputs) -> dict[str, Any]:
    from pipeline.dynamics.step import step_dynamics

    return step_dynamics(i.session, i.trial, i.out, i.config, i.model)


def _dynamics_on(config: RunConfig) -> bool:
    return config.dynamics.mode != "off"


STEPS: tuple[Step, ...] = (
    # The longest step: one ONNX pass per video frame (18,000 frames for 10 min at 30 fps).
    Step(
        "pose",
        _pose,
        reads=("the trial's video or keypoints of {camera}",),
        writes=(File("pose/{camera}.npz", "keypoints_2d"),),
        per_camera=True,
        queue="pose",
        soft_s=3300,
        hard_s=3600,
    ),
    Step(
        "triangulation",
        _triangulation,
        reads=("pose/{camera}.npz", "pose/{camera}_people.npy"),
        writes=(
            File("keypoints.trc", "keypoints_trc"),
            File("triangulation_views.npz", "views_2d"),
        ),
        requires=("pose",),
        substeps=("sync", "triangulation", "filtering"),
    ),
    Step(
        "enhancement",
        _enhancement,
        reads=("keypoints.trc", "model/subject_height.json"),
        writes=(File("markers.trc", "markers_trc"), File("markers.c3d", "markers_c3d")),
        requires=("triangulation",),
    ),
    Step(
        "scaling",
        _scaling,
        reads=("markers.trc", "model/subject_height.json"),
        writes=(File("model/scaled_lstm.osim", "scaled_osim", shared=True),),
        requires=("enhancement",),
        roles=frozenset({"static", "self_scaling"}),
        per_session=True,
    ),
    Step(
        "ik",
        _ik,
        reads=("markers.trc", "model/scaled_lstm.osim"),
        writes=(
            File("kinematics.mot", "kinematics_mot"),
            File("kinematics_marker_errors.sto", "ik_errors"),
            File("kinematics_bodies.json", "body_transforms"),
        ),
        requires=("enhancement",),
        soft_s=1800,
        hard_s=1860,
        roles=frozenset({"dynamic", "self_scaling"}),
        needs_model=True,
    ),
    # Re-solves of the trial (cameras left out, 2D keypoints resampled) on a subset of frames:
    # about the IK step's own time by default (uncertainty.ik_budget).
    Step(
        "uncertainty",
        _uncertainty,
        reads=("triangulation_views.npz", "kinematics.mot", "model/scaled_lstm.osim"),
        writes=(File("uncertainty.json", "uncertainty_json"),),
        requires=("ik",),
        soft_s=1800,
        hard_s=1860,
        roles=frozenset({"dynamic", "self_scaling"}),
        needs_model=True,
    ),
    # A Moco solve: 8-15 s for a gait cycle of the 10-DOF walking example, minutes for a 3D
    # model over 2 s; off by default (dynamics.mode).
    Step(
        "dynamics",
        _dynamics,
        reads=("kinematics.mot", "model/scaled_lstm.osim", "model/subject_height.json"),
        writes=(
            File("dynamics_grf.mot", "grf_mot"),
            File("dynamics_grf.xml", "grf_xml"),
            File("dynamics_moments.sto", "joint_moments_sto"),
            File("dynamics_id.sto", "inverse_dynamics_sto"),
            File("dynamics.json", "dynamics_json"),
        ),
        requires=("ik",),
        soft_s=600,
        hard_s=720,
        roles=frozenset({"dynamic", "self_scaling"}),
        needs_model=True,
        enabled=_dynamics_on,
    ),
)


def steps_for(trial_role: Role, config: RunConfig) -> tuple[Step, ...]:
    """The steps a trial in this role runs with this config, in order (`STEPS` read at each
    call, so a test may swap the table)."""
    return tuple(s for s in STEPS if trial_role in s.roles and s.enabled(config))


def configured_steps(config: RunConfig) -> tuple[str, ...]:
    """The recorded steps a run with this config may do, whatever its trial's role: a run's
    RunSteps (a step its config turns off is not one of them)."""
    return tuple(n for s in STEPS if s.enabled(config) for n in s.recorded)


def recorded_steps() -> tuple[str, ...]:
    """Every recorded step (the database's StepName), in order."""
    return tuple(n for s in STEPS for n in s.recorded)


def by_name(name: str) -> Step:
    return next(s for s in STEPS if s.name == name)


#: A trial's steps as (report entry, call), in order.
Plan = list[tuple[str, Callable[[], dict[str, Any]]]]


def plan(table: tuple[Step, ...], inputs: StepInputs, cameras: Callable[[], Sequence[str]]) -> Plan:
    """Each step as its report entry and a call; a per-camera step once per camera
    (``<name>:<camera>``)."""
    out: Plan = []
    for step in table:
        if step.per_camera:
            out += [
                (f"{step.name}:{c}", partial(step.run, replace(inputs, camera=c)))
                for c in cameras()
            ]
        else:
            out.append((step.name, partial(step.run, inputs)))
    return out


def split_at_session(
    table: tuple[Step, ...],
) -> tuple[tuple[Step, ...], tuple[Step, ...], tuple[Step, ...]]:
    """The steps before the first once-per-session one, the once-per-session ones, the rest."""
    first = next(i for i, s in enumerate(table) if s.per_session)
    rest = table[first:]
    return (
        table[:first],
        tuple(s for s in rest if s.per_session),
        tuple(s for s in rest if not s.per_session),
    )
