"""Reports of the one schema (pipeline.report) for tests of what reads them: the steps' results
as the executors hold them (by entry: ``pose:<camera>``, ``triangulation``...), the rest
minimal but valid, built by the same :func:`pipeline.report.trial_report` as a real run's."""

from __future__ import annotations

from typing import Any

from pipeline.report import TrialReport, step_entry, trial_report

VERSIONS: dict[str, Any] = {
    "markerflow": "0.0.0",
    "opensim": "4.5",
    "algorithms": {},
    "models": {"enhancer": {"name": "opencap-v0.3", "version": "0.3"}, "pose": {"name": "stub"}},
}


def pose_result(camera: str, **fields: Any) -> tuple[str, dict[str, Any]]:
    """A pose step's entry and result: ``("pose:cam0", {...})``."""
    result = {"camera": camera, "frames": 100, "fps": 60.0, "source": "stub", "layout": "body-25"}
    return step_entry("pose", camera), result | fields


def triangulation(**fields: Any) -> dict[str, Any]:
    """A triangulation result with its required fields; ``fields`` replace or add."""
    base = {"frames": 100, "fps": 60.0, "first_frame": {}, "sync_method": "none"}
    return base | fields


def make_report(
    results: dict[str, dict[str, Any]],
    *,
    trial: str = "walk",
    kind: str = "dynamic",
    seconds: dict[str, float] | None = None,
    status: str = "done",
    failure: dict[str, str] | None = None,
) -> TrialReport:
    return trial_report(
        trial=trial,
        kind=kind,
        results=results,
        seconds=dict.fromkeys(results, 1.0) if seconds is None else seconds,
        versions=VERSIONS,
        config={},
        status=status,
        failure=failure,
    )
