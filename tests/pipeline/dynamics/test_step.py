"""The dynamics step in the run engine (`pipeline.run.process`), on a processed trial made of
OpenSim's walking example (tests/data, CC BY 3.0): its table entry writes every file it
declares, its result is typed in the report, the loads and moments are normalised by the
model's weight and the subject's height, and an unconverged solve fails the step, naming
what to change, while the kinematics stay as they were."""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import RunConfig
from pipeline.dynamics.outputs import read_table
from pipeline.outputs import scaled_model_path, trial_dir
from pipeline.report import DynamicsResult, read_report
from pipeline.run import process
from pipeline.run.steps import by_name
from pipeline.session import Session, SubjectInfo, TrialSpec

DATA = Path(__file__).resolve().parents[2] / "data/opensim-gait10dof18musc"
HEIGHT_M = 1.8
#: The reduced problem of test_dynamics.py: 0.2 s of right stance on 10 mesh intervals.
REDUCED = {
    "mode": "torque",
    "window_start_s": 0.7,
    "window_end_s": 0.9,
    "mesh_intervals": 10,
    "padding_s": 0.05,
    "constraint_tolerance": 1e-2,
    "belt_speed_m_s": 1.13,
}


def _processed(tmp_path: Path) -> tuple[Session, TrialSpec, Path]:
    """An output folder as process leaves it after IK: the scaled model and the kinematics."""
    trial = TrialSpec("walk", "dynamic", {"cam0": tmp_path / "unused.npz"}, "keypoints")
    session = Session(tmp_path, SubjectInfo(HEIGHT_M, 72.6, None), (), (trial,))
    out = tmp_path / "out"
    scaled_model_path(out).parent.mkdir(parents=True)
    shutil.copy(DATA / "subject01.osim", scaled_model_path(out))
    trial_dir(out, trial).mkdir()
    shutil.copy(DATA / "subject01_walk_IK.mot", trial_dir(out, trial) / "kinematics.mot")
    return session, trial, out


def _run(session: Session, trial: TrialSpec, out: Path, dynamics: dict) -> dict:
    config = replace(RunConfig.from_dict({"dynamics": dynamics}), ik_workers=1)
    return process.process_trial(session, trial, out, config, steps=(by_name("dynamics"),))


@pytest.fixture(scope="module")
def solved(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    session, trial, out = _processed(tmp_path_factory.mktemp("step"))
    return _run(session, trial, out, REDUCED), trial_dir(out, trial)


def test_the_step_writes_every_file_it_declares_with_a_typed_result(solved) -> None:
    report, tdir = solved
    assert report["status"] == "done", report.get("error")
    for f in by_name("dynamics").writes:
        assert (tdir / f.name).stat().st_size > 0, f.name
    result = read_report(report).steps.dynamics
    assert isinstance(result, DynamicsResult)
    assert result.status == "Solve_Succeeded" and result.iterations > 0
    assert result.window_s == pytest.approx([0.7, 0.9], abs=1e-3)
    assert result.moment_unit == "%BW*ht" and result.height_m == HEIGHT_M
    # The ExternalLoads file names its .mot beside it, as the downloads keep them.
    assert "<datafile>dynamics_grf.mot</datafile>" in (tdir / "dynamics_grf.xml").read_text()


def test_the_plotted_loads_and_moments_are_the_files_normalised(solved) -> None:
    report, tdir = solved
    doc = json.loads((tdir / "dynamics.json").read_text())
    bw = doc["body_weight_n"]
    assert bw == pytest.approx(read_report(report).steps.dynamics.body_weight_n)
    grf = read_table(tdir / "dynamics_grf.mot")
    vertical_r = np.array(doc["series"]["grf_pct_bw"]["r"]["y"])
    assert vertical_r == pytest.approx(
        100 * grf.column("ground_force_r_vy") / bw, abs=2e-3
    )  # rounded to 3 decimals
    # Right stance, the left foot leaving the ground at 0.79 s (the plates): together they
    # carry about body weight, and the left foot nothing at the end.
    vertical_l = np.array(doc["series"]["grf_pct_bw"]["l"]["y"])
    assert 60 < (vertical_r + vertical_l).mean() < 150
    assert vertical_l[-1] < 5 < vertical_l[0]
    assert doc["peak_vertical_grf_pct_bw"]["r"] == pytest.approx(vertical_r.max(), abs=0.01)
    moments = read_table(tdir / "dynamics_moments.sto")
    knee = np.array(doc["series"]["moments"]["knee_angle_r"])
    expected = 100 * moments.column("knee_angle_r_moment") / (bw * HEIGHT_M)
    assert knee == pytest.approx(expected, abs=2e-3)
    inverse = read_table(tdir / "dynamics_id.sto")
    hip = np.array(doc["series"]["id_moments"]["hip_flexion_r"])
    assert hip == pytest.approx(
        100 * inverse.column("hip_flexion_r_moment") / (bw * HEIGHT_M), abs=2e-3
    )


def test_an_unconverged_solve_fails_the_step_and_leaves_the_kinematics(tmp_path: Path) -> None:
    session, trial, out = _processed(tmp_path)
    kinematics = trial_dir(out, trial) / "kinematics.mot"
    before = hashlib.sha256(kinematics.read_bytes()).hexdigest()
    report = _run(session, trial, out, {**REDUCED, "max_iterations": 1})
    assert report["status"] == "failed" and report["failed_step"] == "dynamics"
    assert report["error_type"] == "DynamicsError"
    assert "did not converge" in report["error"] and "dynamics.max_iterations" in report["error"]
    assert hashlib.sha256(kinematics.read_bytes()).hexdigest() == before
    assert not (trial_dir(out, trial) / "dynamics.json").exists()
