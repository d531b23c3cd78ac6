"""The dynamics step through the service: a real Celery worker on SQLite runs it after IK when
the run's config turns it on, stores its files as artifacts and its typed result in the
report; an unconverged solve fails the step and the run with the solver's reason, and keeps
the kinematics. The subject stands still (a synthetic stance), where the answer is known: the
feet carry body weight."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.config import CameraSelection, RunConfig
from pipeline.report import read_report
from pipeline.stage_configs import SyncConfig, UncertaintyConfig
from services.db.engine import session_scope
from services.db.enums import RunStatus, StepName, StepStatus, TrialKind
from services.db.tables import Run, Trial
from tests.services.worker import scene
from tests.services.worker.conftest import Stack, artifact_rows, wait_runs

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]

#: 0.3 s of the stance on 10 mesh intervals: about 12 iterations, a few seconds.
DYNAMICS = {"mode": "torque", "window_start_s": 0.5, "window_end_s": 0.8, "mesh_intervals": 10}
DYNAMICS_KINDS = {
    "grf_mot",
    "grf_xml",
    "joint_moments_sto",
    "inverse_dynamics_sto",
    "dynamics_json",
}


def _settings(**dynamics: object) -> dict:
    base = RunConfig(
        selection=CameraSelection(("cam0", "cam1")),
        sync=SyncConfig(method="none"),
        uncertainty=UncertaintyConfig(mode="off"),
    ).to_dict()
    return {**base, "dynamics": {**base["dynamics"], **DYNAMICS, **dynamics}}


def _artifact(stack: Stack, run_id: int, kind: str):
    key = next(r[2] for r in artifact_rows(stack.url, run_id) if r[1] == kind)
    return stack.store.path_for(key)


def test_the_worker_runs_dynamics_after_ik_and_a_failed_solve_keeps_the_kinematics(
    sqlite_stack: Stack,
) -> None:
    trials = {
        "static": (TrialKind.STATIC, "static", None),
        "stand": (TrialKind.DYNAMIC, "static", 2.0),
        "stuck": (TrialKind.DYNAMIC, "static", 2.0),
    }
    ids = scene.make_session(
        sqlite_stack.url,
        sqlite_stack.store,
        sqlite_stack.tmp,
        trials,
        queue=("static", "stand"),
        settings=_settings(),
    )
    with session_scope(sqlite_stack.url) as db:
        stuck = db.get_one(Trial, ids.trials["stuck"].trial_id)
        stuck_run = scene.queue_run(db, stuck, _settings(max_iterations=1)).id
    run_ids = [ids.trials["static"].run_id, ids.trials["stand"].run_id, stuck_run]
    for run_id in run_ids:
        sqlite_stack.dispatcher.enqueue_run(run_id)
    wait_runs(sqlite_stack, run_ids, timeout_s=400.0)

    stand = ids.trials["stand"].run_id
    with session_scope(sqlite_stack.url) as db:
        run = db.get_one(Run, stand)
        assert run.status == RunStatus.DONE, (run.error_type, run.error_message)
        steps = {s.name: s.status for s in run.steps}
        assert steps[StepName.DYNAMICS] == StepStatus.DONE
        failed = db.get_one(Run, stuck_run)
        assert failed.status == RunStatus.FAILED
        failed_steps = {s.name: s.status for s in failed.steps}
        assert failed_steps[StepName.DYNAMICS] == StepStatus.FAILED
        assert failed_steps[StepName.IK] == StepStatus.DONE
        assert "did not converge" in (failed.error_message or "")
        assert "dynamics.max_iterations" in (failed.error_message or "")

    kinds = {r[1] for r in artifact_rows(sqlite_stack.url, stand)}
    assert DYNAMICS_KINDS <= kinds
    report = read_report(_artifact(sqlite_stack, stand, "report_json"))
    assert report.steps.dynamics is not None
    assert report.steps.dynamics.status == "Solve_Succeeded"
    assert report.steps.dynamics.moment_unit == "%BW*ht"
    # Standing still, the feet carry the body's weight: the sum of both vertical forces.
    series = json.loads(_artifact(sqlite_stack, stand, "dynamics_json").read_text())["series"]
    vertical = np.array(series["grf_pct_bw"]["r"]["y"]) + np.array(series["grf_pct_bw"]["l"]["y"])
    assert vertical.mean() == pytest.approx(100.0, abs=5.0), vertical

    # The failed solve kept everything up to IK, and stored nothing of its own.
    stuck_kinds = {r[1] for r in artifact_rows(sqlite_stack.url, stuck_run)}
    assert "kinematics_mot" in stuck_kinds and not (DYNAMICS_KINDS & stuck_kinds)
    assert _artifact(sqlite_stack, stuck_run, "kinematics_mot").stat().st_size > 0
