"""The same capture session through `markerflow process`'s engine (`process_session`, in this
process) and through the service (a real Celery worker on SQLite): with a static trial and two
dynamic ones, and with no static trial (the model then scales on the standing frames of both
dynamic trials, in both paths). The kinematics and the scaled models must be the same."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import RunConfig
from pipeline.io.mot import read_mot
from pipeline.outputs import scaled_model_path, trial_dir
from pipeline.report import read_report
from pipeline.run.process import process_session
from pipeline.session import Session, SubjectInfo, TrialSpec
from services.db.engine import session_scope
from services.db.enums import RunStatus, TrialKind
from services.db.tables import Run
from tests.services.worker import scene
from tests.services.worker.conftest import Stack, artifact_rows, wait_runs

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]

#: degrees for rotations, metres for the pelvis translations
ANGLE_TOL = 0.01
TRANSLATION_TOL_M = 1e-5

Trials = dict[str, tuple[TrialKind, str, float | None]]
CASES: dict[str, Trials] = {
    "static and two dynamic": {
        "static": (TrialKind.STATIC, "static", None),
        "walk": (TrialKind.DYNAMIC, "walk", 3.0),
        "squat": (TrialKind.DYNAMIC, "squat", 4.0),
    },
    "no static, two dynamic": {
        "walk": (TrialKind.DYNAMIC, "walk", 3.0),
        "squat": (TrialKind.DYNAMIC, "squat", 4.0),
    },
}


def _cli_session(root: Path, trials: Trials) -> Session:
    """The session as a folder of keypoint files, as `markerflow process` reads one."""
    cams = scene.cameras()
    root.mkdir(parents=True)
    specs = []
    for name, (kind, motion, duration_s) in trials.items():
        sources = {
            c.name: scene.keypoint_npz(motion, duration_s, c, root / f"{name}_{c.name}.npz")
            for c in cams
        }
        specs.append(TrialSpec(name, kind.value, sources, source_kind="keypoints"))
    subject = scene.trial("static").subject
    return Session(
        root=root,
        subject=SubjectInfo(subject.height_m, subject.mass_kg, None),
        cameras=tuple(cams),
        trials=tuple(specs),
    )


def _artifact(stack: Stack, run_id: int, kind: str) -> Path:
    key = next(r[2] for r in artifact_rows(stack.url, run_id) if r[1] == kind)
    return stack.store.path_for(key)


def _keys(doc: object, at: str = "") -> set[str]:
    """Every key path of a JSON document (lists by their first item), ids and timings aside."""
    if isinstance(doc, list):
        return _keys(doc[0], f"{at}[]") if doc else set()
    if not isinstance(doc, dict):
        return set()
    out = set()
    for key, value in doc.items():
        path = f"{at}.{key}" if at else key
        out |= {path} | _keys(value, path)
    return {p for p in out if not p.startswith(("service.", "resources."))}


def _model_text(path: Path) -> str:
    """The scaled model without the file paths it names (they differ between the two
    output folders, and say nothing of the model)."""
    return re.sub(r"<(\w*file\w*)>[^<]*</\1>", r"<\1/>", path.read_text())


@pytest.mark.parametrize("case", list(CASES))
def test_the_cli_and_the_service_give_the_same_kinematics(
    sqlite_stack: Stack, tmp_path: Path, case: str
) -> None:
    trials = CASES[case]
    ids = scene.make_session(sqlite_stack.url, sqlite_stack.store, sqlite_stack.tmp, trials)
    run_ids = [t.run_id for t in ids.trials.values()]
    for run_id in run_ids:
        sqlite_stack.dispatcher.enqueue_run(run_id)

    session = _cli_session(tmp_path / "session", trials)
    out = tmp_path / "out"
    reports = process_session(session, out, RunConfig.from_dict(scene.SETTINGS))
    assert all(r["status"] == "done" for r in reports.values()), reports

    wait_runs(sqlite_stack, run_ids, timeout_s=400.0)
    with session_scope(sqlite_stack.url) as db:
        for run_id in run_ids:
            run = db.get_one(Run, run_id)
            assert run.status == RunStatus.DONE, (run_id, run.error_type, run.error_message)

    # Both reports fit the one schema, with the same keys all the way down (the values differ:
    # timings, the service's run ids).
    for name in trials:
        cli_report = read_report(trial_dir(out, session.trial(name)) / "report.json")
        service_report = read_report(
            _artifact(sqlite_stack, ids.trials[name].run_id, "report_json")
        )
        assert _keys(service_report.model_dump()) == _keys(cli_report.model_dump())

    cli_model = _model_text(scaled_model_path(out))
    static = "static" in trials
    for name, (kind, _, _) in trials.items():
        run_id = ids.trials[name].run_id
        if kind == TrialKind.STATIC or not static:  # the runs that scaled a model
            assert _model_text(_artifact(sqlite_stack, run_id, "scaled_osim")) == cli_model, name
        if kind == TrialKind.STATIC:
            continue
        cli = read_mot(trial_dir(out, session.trial(name)) / "kinematics.mot")
        service = read_mot(_artifact(sqlite_stack, run_id, "kinematics_mot"))
        assert service.names == cli.names
        assert service.values.shape == cli.values.shape
        diff = np.abs(service.values - cli.values)
        translations = [i for i, n in enumerate(cli.names) if n.endswith(("_tx", "_ty", "_tz"))]
        rotations = [i for i in range(len(cli.names)) if i not in translations]
        assert np.nanmax(diff[:, rotations]) <= ANGLE_TOL, (name, np.nanmax(diff[:, rotations]))
        assert np.nanmax(diff[:, translations]) <= TRANSLATION_TOL_M, name
