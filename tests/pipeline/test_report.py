"""The one report schema (pipeline.report): what both executors write validates, an older
report of either shape opens, and a report that breaks the schema fails with the field named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.report import (
    SCHEMA_VERSION,
    ReportError,
    TrialReport,
    read_report,
    step_entry,
    trial_report,
)

POSE = {"frames": 10, "fps": 60.0, "source": "stub", "layout": "body-25", "warnings": []}
TRI = {
    "frames": 10,
    "fps": 60.0,
    "first_frame": {"cam0": 3, "cam1": 0},
    "sync_method": "reprojection",
    "sync": {"cam0": {"offset_frames": 3, "status": "ok"}, "cam1": {"offset_frames": 0}},
    "reprojection_px": {"mean": 2.5, "median": 2.0},
    "gaps": [],
}
ENH = {"model": "opencap-v0.3", "version": "0.3", "layout": "body-25", "invalid_frames": 0}
IK = {"frames": 10, "marker_rms_mm": {"mean": 20.0, "max": 30.0}, "workers": 1}
VERSIONS = {
    "markerflow": "0.1.0",
    "opensim": "4.6",
    "algorithms": {"ik": "x"},
    "models": {"enhancer": {"name": "opencap-v0.3", "version": "0.3"}},
}


def _results() -> dict[str, dict]:
    return {
        step_entry("pose", "cam0"): {**POSE, "camera": "cam0"},
        step_entry("pose", "cam1"): {**POSE, "camera": "cam1"},
        "triangulation": TRI,
        "enhancement": ENH,
        "ik": IK,
    }


def _report(**kw) -> TrialReport:
    results = kw.pop("results", _results())
    return trial_report(
        trial="walk",
        kind="dynamic",
        results=results,
        seconds={k: 1.0 for k in results},
        versions=VERSIONS,
        config={"filter": {}},
        **kw,
    )


def test_a_report_keeps_every_field_and_types_the_read_ones() -> None:
    report = _report()
    assert report.schema_version == SCHEMA_VERSION
    assert report.steps.triangulation.first_frame == {"cam0": 3, "cam1": 0}
    assert report.steps.triangulation.sync["cam0"].offset_frames == 3
    assert report.steps.pose["cam1"].layout == "body-25"
    assert report.steps.ik.marker_rms_mm.mean == 20.0
    assert report.steps.scaling is None
    # fields the schema does not type are kept as the step wrote them
    assert report.step("triangulation")["reprojection_px"]["median"] == 2.0
    assert report.step("ik")["workers"] == 1 and report.step("scaling") == {}
    # and the JSON reads back to the same report
    assert read_report(json.loads(report.model_dump_json())) == report


def test_a_report_that_breaks_the_schema_fails_naming_the_field(tmp_path: Path) -> None:
    bad = {**_results(), "triangulation": {**TRI, "first_frame": {"cam0": "three"}}}
    with pytest.raises(ReportError, match="first_frame"):
        _report(results=bad)
    missing = {**_results(), "ik": {"frames": 10}}
    with pytest.raises(ReportError, match="marker_rms_mm"):
        _report(results=missing)
    path = tmp_path / "report.json"
    path.write_text(json.dumps({**_report().model_dump(mode="json"), "surprise": 1}))
    with pytest.raises(ReportError, match="surprise"):
        read_report(path)
    path.write_text("[1, 2]")
    with pytest.raises(ReportError, match="not a JSON object"):
        read_report(path)


def test_a_cli_report_from_before_the_schema_opens() -> None:
    old = {
        "trial": "walk",
        "kind": "dynamic",
        "steps": _results(),
        "seconds": {k: 1.0 for k in _results()},
        "versions": {
            "markerflow": "0.1.0",
            "opensim": "4.6",
            "enhancer": "opencap-v0.3",
            "pose": "auto",
            "ik": "x",
        },
        "config": {},
        "resources": {"ik_workers": 2},
        "status": "done",
    }
    report = read_report(old)
    assert list(report.steps.pose) == ["cam0", "cam1"]
    assert report.versions.models["enhancer"].version == "0.3"
    assert report.versions.algorithms == {"ik": "x"} and report.service is None


def test_a_worker_report_from_before_the_schema_opens() -> None:
    steps = {f"pose-cam{i}": {**POSE, "camera": c} for i, c in enumerate(("left", "right"))}
    old = {
        "trial": "walk",
        "trial_id": 4,
        "run_id": 9,
        "kind": "dynamic",
        "status": "done",
        "steps": {**steps, "triangulation": TRI, "enhancement": ENH, "ik": IK},
        "seconds": {"pose": 2.0, "sync": 0.1, "triangulation": 0.5},
        "versions": {
            "markerflow": "0.1.0",
            "opensim": "4.6",
            "ik": "x",
            "models": {"enhancer": {"name": "opencap-v0.3", "version": "0.3"}},
        },
        "config": {},
        "settings": {},
    }
    report = read_report(old)
    assert list(report.steps.pose) == ["left", "right"]
    assert report.service.run_id == 9 and report.versions.models["enhancer"].name == "opencap-v0.3"
