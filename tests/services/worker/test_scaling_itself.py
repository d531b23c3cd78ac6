"""A session with no static trial through the worker: each dynamic run scales the model on
its own trial (pipeline.opensim.scaling_source: the frames where it stands), and a subject
with no height has it estimated from the keypoints."""

from __future__ import annotations

import json

import pytest
from sqlalchemy import select

from pipeline.config import RunConfig
from pipeline.io.mot import read_mot
from pipeline.metrics import kinematic_error
from services.db.engine import session_scope
from services.db.enums import ArtifactKind, RunStatus, StepName, StepStatus, TrialKind
from services.db.runs import settings_hash
from services.db.tables import Run, RunStep
from tests.services.worker import scene
from tests.services.worker.conftest import Stack, artifact_rows, wait_runs

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]

KINDS = {
    ArtifactKind.KEYPOINTS_2D,
    ArtifactKind.KEYPOINTS_TRC,
    ArtifactKind.MARKERS_TRC,
    ArtifactKind.MARKERS_C3D,
    ArtifactKind.SCALED_OSIM,
    ArtifactKind.KINEMATICS_MOT,
    ArtifactKind.IK_ERRORS,
    ArtifactKind.BODY_TRANSFORMS,
    ArtifactKind.REPORT_JSON,
    ArtifactKind.VIEWS_2D,
    ArtifactKind.UNCERTAINTY_JSON,
}
# Looser than with a static trial: the model is scaled on 0.2 s of a moving subject.
MEAN_ROTATION_TOL_DEG = 8.0


def _report(stack: Stack, run_id: int) -> dict:
    key = next(r[2] for r in artifact_rows(stack.url, run_id) if r[1] == "report_json")
    return json.loads(stack.store.path_for(key).read_text())


def test_a_session_without_a_static_trial_scales_on_the_dynamic_trial(
    sqlite_stack: Stack,
) -> None:
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {"jump": (TrialKind.DYNAMIC, "drop_jump", None)},
        known_height=False,
    )
    run_id = ids.trials["jump"].run_id
    sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_runs(sqlite_stack, [run_id], timeout_s=120.0)

    with session_scope(sqlite_stack.url) as db:
        run = db.get_one(Run, run_id)
        steps = {s.name: s for s in db.scalars(select(RunStep).where(RunStep.run_id == run_id))}
    assert run.status == RunStatus.DONE, (run.error_type, run.error_message)
    for step in steps.values():
        assert step.status == StepStatus.DONE, step.name
    assert steps[StepName.SCALING].attempts == 1 and steps[StepName.SCALING].seconds > 0
    assert steps[StepName.IK].seconds > 0
    rows = artifact_rows(sqlite_stack.url, run_id)
    assert {ArtifactKind(r[1]) for r in rows} == KINDS

    report = _report(sqlite_stack, run_id)
    assert report["status"] == "done"
    # The stored config reproduces the run exactly: read back whole, same hash, and what the
    # pipeline reports it ran.
    again = RunConfig.from_dict(run.settings)
    assert again.to_dict() == run.settings and settings_hash(again.to_dict()) == run.settings_hash
    assert report["config"] == run.settings
    scaled_on = report["steps"]["scaling"]["scaled_on"]
    assert scaled_on["kind"] == "dynamic" and scaled_on["frames"] > 0
    assert "scaling" in report["seconds"] and "ik" in report["seconds"]
    height = report["steps"]["enhancement"]["subject_height"]
    truth_height = scene.trial("drop_jump").subject.height_m
    assert height["source"] == "estimated"
    assert abs(height["height_m"] - truth_height) < 0.1 * truth_height, (height, truth_height)

    mot_key = next(r[2] for r in rows if r[1] == "kinematics_mot")
    err = kinematic_error(
        scene.trial("drop_jump").coordinates, read_mot(sqlite_stack.store.path_for(mot_key))
    )
    assert err.rot_mean_deg < MEAN_ROTATION_TOL_DEG, err.summary()


def test_with_an_unprocessed_static_trial_the_dynamic_run_does_not_scale_itself(
    sqlite_stack: Stack,
) -> None:
    """Queued while the session has a static trial that is never processed: the dynamic run
    does not scale itself, and its IK says to process the static trial first."""
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        {
            "static": (TrialKind.STATIC, "static", None),
            "jump": (TrialKind.DYNAMIC, "drop_jump", None),
        },
        queue=("jump",),
    )
    run_id = ids.trials["jump"].run_id
    sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_runs(sqlite_stack, [run_id])
    with session_scope(sqlite_stack.url) as db:
        run = db.get_one(Run, run_id)
        scaling = db.scalar(
            select(RunStep).where(RunStep.run_id == run_id, RunStep.name == StepName.SCALING)
        )
    assert run.status == RunStatus.FAILED and "process the static trial first" in run.error_message
    assert scaling.attempts == 0
    assert "scaled_osim" not in {r[1] for r in artifact_rows(sqlite_stack.url, run_id)}
