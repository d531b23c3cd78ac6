"""The steps' table: process_trial's plan and process_session's order come from it, so a step
added to the table (and only there) runs."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from pipeline.config import RunConfig
from pipeline.run import process, steps
from pipeline.run.steps import STEPS, Step, StepInputs, recorded_steps, role, steps_for


def test_the_roles_steps_are_the_documented_order() -> None:
    names = {r: [s.name for s in steps_for(r, RunConfig())] for r in steps.ROLES}
    common = ["pose", "triangulation", "enhancement"]
    assert names == {
        "static": [*common, "scaling"],
        "dynamic": [*common, "ik", "uncertainty"],
        "self_scaling": [*common, "scaling", "ik", "uncertainty"],
    }
    # Dynamics is in a run's plan only when its config turns it on, and only after IK.
    on = RunConfig.from_dict({"dynamics": {"mode": "torque"}})
    with_dynamics = {r: [s.name for s in steps_for(r, on)] for r in steps.ROLES}
    assert with_dynamics == {
        "static": names["static"],
        "dynamic": [*names["dynamic"], "dynamics"],
        "self_scaling": [*names["self_scaling"], "dynamics"],
    }
    assert role("static") == "static" and role("static", True) == "static"
    assert role("dynamic") == "dynamic" and role("dynamic", True) == "self_scaling"
    expected = (
        "pose",
        "sync",
        "triangulation",
        "filtering",
        "enhancement",
        "scaling",
        "ik",
        "uncertainty",
        "dynamics",
    )
    assert recorded_steps() == expected


def test_every_requirement_is_an_earlier_step() -> None:
    for i, step in enumerate(STEPS):
        earlier = {s.name for s in STEPS[:i]}
        assert set(step.requires) <= earlier, step.name
        assert step.soft_s < step.hard_s and step.queue in ("pose", "cpu")


def test_the_table_loads_neither_opensim_nor_onnxruntime() -> None:
    """The API routes tasks from it, and must stay light."""
    code = (
        "import sys, pipeline.run.steps; "
        "heavy = ('opensim', 'onnxruntime', 'pipeline.run.process'); "
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


#: The fields pipeline.report types, so that the fakes' report fits its schema.
_TYPED: dict[str, dict[str, Any]] = {
    "pose": {"frames": 1, "fps": 60.0, "source": "fake", "layout": "body-25"},
    "triangulation": {"frames": 1, "fps": 60.0, "first_frame": {}, "sync_method": "none"},
    "enhancement": {"model": "fake", "version": "0"},
    "scaling": {"scaled_on": {}},
    "ik": {"frames": 1, "marker_rms_mm": {"mean": 0.0, "max": 0.0}},
}


class _Calls:
    """Stand-in step functions that log their calls instead of computing."""

    def __init__(self) -> None:
        self.log: list[tuple[str, str, str | None]] = []

    def fake(self, step: Step) -> Step:
        def run(i: StepInputs) -> dict[str, Any]:
            self.log.append((step.name, i.trial.name, i.camera))
            typed = {**_TYPED.get(step.name, {}), "camera": i.camera} if i.camera else {}
            return {**_TYPED.get(step.name, {}), **typed, "ran": step.name}

        return dataclasses.replace(step, run=run)


def _with_extra_step(monkeypatch: pytest.MonkeyPatch, calls: _Calls) -> None:
    """The table with every function faked and one more step, `check`, after enhancement."""
    table = [calls.fake(s) for s in STEPS]
    at = [s.name for s in table].index("enhancement") + 1
    extra = Step(
        "check", lambda i: {}, reads=("markers.trc",), writes=(), requires=("enhancement",)
    )
    table.insert(at, calls.fake(extra))
    monkeypatch.setattr(steps, "STEPS", tuple(table))


def _session(*trials: tuple[str, str]) -> SimpleNamespace:
    specs = [SimpleNamespace(name=n, kind=k) for n, k in trials]
    static = next((t for t in specs if t.kind == "static"), None)
    return SimpleNamespace(
        camera_names=("cam0", "cam1"),
        trials=specs,
        static_trial=static,
        subject=SimpleNamespace(height_m=1.75),
    )


def test_an_added_step_runs_in_each_trial(monkeypatch, tmp_path: Path) -> None:
    calls = _Calls()
    _with_extra_step(monkeypatch, calls)
    session = _session(("still", "static"), ("walk", "dynamic"))
    reports = process.process_session(session, tmp_path, RunConfig(ik_workers=1))
    poses = ["pose:cam0", "pose:cam1"]
    assert list(reports["still"]["seconds"]) == [
        *poses,
        "triangulation",
        "enhancement",
        "check",
        "scaling",
    ]
    walk = [*poses, "triangulation", "enhancement", "check", "ik", "uncertainty"]
    assert list(reports["walk"]["seconds"]) == walk
    # the added step's result is in the report, beside the typed ones
    assert reports["walk"]["steps"]["check"] == {"ran": "check"}
    assert list(reports["walk"]["steps"]["pose"]) == ["cam0", "cam1"]
    assert "ik" not in reports["still"]["steps"]
    assert [c for c in calls.log if c[0] == "check"] == [
        ("check", "still", None),
        ("check", "walk", None),
    ]
    written = json.loads((tmp_path / "walk" / "report.json").read_text())
    assert written["status"] == "done" and "check" in written["seconds"]


def test_with_no_static_trial_the_session_step_runs_once(monkeypatch, tmp_path: Path) -> None:
    calls = _Calls()
    _with_extra_step(monkeypatch, calls)
    session = _session(("walk", "dynamic"), ("run", "dynamic"))
    reports = process.process_session(session, tmp_path, RunConfig(ik_workers=1))
    tail = ["triangulation", "enhancement", "check", "scaling", "ik", "uncertainty"]
    assert list(reports["run"]["seconds"]) == ["pose:cam0", "pose:cam1", *tail]
    order = [(name, trial) for name, trial, _ in calls.log if name != "pose"]
    assert order == [
        ("triangulation", "walk"),
        ("enhancement", "walk"),
        ("check", "walk"),
        ("triangulation", "run"),
        ("enhancement", "run"),
        ("check", "run"),
        ("scaling", "walk"),  # once, for both
        ("ik", "walk"),
        ("uncertainty", "walk"),
        ("ik", "run"),
        ("uncertainty", "run"),
    ]
