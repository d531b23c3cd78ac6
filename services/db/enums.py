"""The closed vocabularies stored in the database, and the trial life cycle."""

from __future__ import annotations

import enum

from pipeline.run.steps import recorded_steps
from services.db.errors import IllegalTransitionError


class TrialKind(enum.StrEnum):
    STATIC = "static"
    DYNAMIC = "dynamic"


class TrialStatus(enum.StrEnum):
    CREATED = "created"
    UPLOADED = "uploaded"
    QUEUED = "queued"
    PROCESSING = "processing"
    DONE = "done"
    FAILED = "failed"


# done/failed -> queued is a re-run; queued -> failed covers a job that never started.
TRIAL_TRANSITIONS: dict[TrialStatus, frozenset[TrialStatus]] = {
    TrialStatus.CREATED: frozenset({TrialStatus.UPLOADED}),
    TrialStatus.UPLOADED: frozenset({TrialStatus.QUEUED}),
    TrialStatus.QUEUED: frozenset({TrialStatus.PROCESSING, TrialStatus.FAILED}),
    TrialStatus.PROCESSING: frozenset({TrialStatus.DONE, TrialStatus.FAILED}),
    TrialStatus.DONE: frozenset({TrialStatus.QUEUED}),
    TrialStatus.FAILED: frozenset({TrialStatus.QUEUED}),
}


def check_trial_transition(current: TrialStatus, target: TrialStatus) -> None:
    """Raise IllegalTransitionError unless `current -> target` is allowed.

    Staying in the same status is allowed, so a task delivered twice can repeat its update.
    """
    if target == current or target in TRIAL_TRANSITIONS[current]:
        return
    raise IllegalTransitionError(current.value, target.value)


class UploadKind(enum.StrEnum):
    VIDEO = "video"
    KEYPOINTS = "keypoints"


class RunStatus(enum.StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


# failed -> queued is a retry of the same run with the same settings (see runs.requeue_run).
RUN_TRANSITIONS: dict[RunStatus, frozenset[RunStatus]] = {
    RunStatus.QUEUED: frozenset({RunStatus.RUNNING, RunStatus.FAILED}),
    RunStatus.RUNNING: frozenset({RunStatus.DONE, RunStatus.FAILED}),
    RunStatus.DONE: frozenset(),
    RunStatus.FAILED: frozenset({RunStatus.QUEUED}),
}


def check_run_transition(current: RunStatus, target: RunStatus) -> None:
    """Raise IllegalTransitionError unless `current -> target` is allowed.

    Staying put is allowed (a redelivered task). Done runs stay done: a re-run is a new Run,
    so the old one's settings and results are kept. A failed run may be queued again (a
    retry): it keeps its settings and resumes from its first step that is not done.
    """
    if target == current or target in RUN_TRANSITIONS[current]:
        return
    raise IllegalTransitionError(current.value, target.value)


#: The recorded steps of a run (POSE = "pose", ...), in the order a run executes them: the
#: steps' table's (pipeline.run.steps.recorded_steps), never written out again here. A step added
#: to the table is a StepName at once; the columns' CHECK constraints need a migration, and
#: tests/migrations/test_migrations.py fails until there is one.
StepName = enum.StrEnum(
    "StepName", [(name.upper(), name) for name in recorded_steps()], module=__name__
)


class StepStatus(enum.StrEnum):
    PENDING = "pending"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


class ArtifactKind(enum.StrEnum):
    """Open set: stored without a CHECK constraint so new kinds need no migration."""

    KEYPOINTS_2D = "keypoints_2d"
    KEYPOINTS_TRC = "keypoints_trc"
    MARKERS_TRC = "markers_trc"
    MARKERS_C3D = "markers_c3d"
    KINEMATICS_MOT = "kinematics_mot"
    SCALED_OSIM = "scaled_osim"
    REPORT_JSON = "report_json"
    IK_ERRORS = "ik_errors"
    VIEWS_2D = "views_2d"
    UNCERTAINTY_JSON = "uncertainty_json"
    BODY_TRANSFORMS = "body_transforms"
    GRF_MOT = "grf_mot"
    GRF_XML = "grf_xml"
    JOINT_MOMENTS_STO = "joint_moments_sto"
    INVERSE_DYNAMICS_STO = "inverse_dynamics_sto"
    DYNAMICS_JSON = "dynamics_json"


class Sex(enum.StrEnum):
    FEMALE = "female"
    MALE = "male"
    OTHER = "other"
