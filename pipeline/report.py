"""The one report of a trial's run, ``report.json``: `markerflow process` and the service's
finalize task both build it with :func:`trial_report`, the API serves it as
``GET /runs/{id}/report``, and the CLI's summary, the dashboard and the benchmarks read it with
:func:`read_report`. A step's result keeps every field its step wrote; the fields read elsewhere
are typed here, so a report that lacks one, or holds one of the wrong type, fails to load.

Reports written before the schema (no ``schema_version``: the CLI's with ``pose:<camera>``
keys and ``versions.enhancer`` a string, the worker's with ``pose-cam<i>`` keys and
``versions.models``) open through :func:`upgrade`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Final, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from pipeline.errors import PipelineError

SCHEMA_VERSION: Final = 2


class ReportError(PipelineError):
    """A report.json that is not a report of any version we wrote."""


class _Result(BaseModel):
    """A step's result: the typed fields, and every other field as the step wrote it."""

    model_config = ConfigDict(extra="allow", frozen=True)


class PoseResult(_Result):
    camera: str
    frames: int
    fps: float | None
    source: str
    layout: str
    warnings: list[str] = []


class Reprojection(_Result):
    mean: float | None = None


class CameraSync(_Result):
    offset_frames: int
    status: str | None = None
    still: bool | None = None


class Swaps(_Result):
    frames: int


class TriangulationResult(_Result):
    frames: int
    fps: float
    #: frame 0 of keypoints.trc is this frame of each camera's own recording
    first_frame: dict[str, int]
    sync_method: str
    sync: dict[str, CameraSync] = {}
    reprojection_px: Reprojection = Reprojection()
    per_camera: dict[str, Any] = {}
    threshold_px: float | None = None
    flagged_frames: int | None = None
    flagged_points: int | None = None
    interpolated_points: int | None = None
    left_right_swaps: dict[str, Swaps] = {}
    warnings: list[str] = []


class SubjectHeight(_Result):
    height_m: float
    #: "session" (given) or "estimated" (from the keypoints)
    source: str


class EnhancementResult(_Result):
    model: str
    version: str
    layout: str | None = None
    invalid_frames: int = 0
    subject_height: SubjectHeight | None = None


class ScalingResult(_Result):
    scaled_on: dict[str, Any]


class MarkerRms(_Result):
    mean: float
    max: float


class IkResult(_Result):
    frames: int
    marker_rms_mm: MarkerRms
    #: the solve alone, and the body transforms after it (pipeline.opensim.body_transforms)
    ik_solve_s: float | None = None
    body_transforms_s: float | None = None


class TrustFlag(_Result):
    message: str
    reason: str | None = None
    camera: str | None = None


class DofInterval(_Result):
    sigma_deg: float | None = None
    bound95_deg: float | None = None
    measured_deg: float | None = None


class UncertaintyResult(_Result):
    flags: list[TrustFlag] = []
    dofs: dict[str, DofInterval] = {}
    flagged: bool = False
    poorly_observed: list[str] = []


class DynamicsResult(_Result):
    """The dynamics step (pipeline.dynamics.step): the solve and the loads' scale."""

    mode: str
    status: str
    iterations: int
    solve_s: float
    window_s: list[float]
    floor_height_m: float
    body_weight_n: float
    height_m: float | None = None
    #: "%BW*ht" (moments normalised by body weight x height) or "N*m"
    moment_unit: str
    peak_vertical_grf_pct_bw: dict[str, float]


class Steps(BaseModel):
    """Each step's result, by name; a per-camera step's by camera. A step not run is None."""

    model_config = ConfigDict(extra="allow", frozen=True)

    pose: dict[str, PoseResult] = {}
    triangulation: TriangulationResult | None = None
    enhancement: EnhancementResult | None = None
    scaling: ScalingResult | None = None
    ik: IkResult | None = None
    uncertainty: UncertaintyResult | None = None
    dynamics: DynamicsResult | None = None


class ModelVersion(BaseModel):
    model_config = ConfigDict(frozen=True)

    name: str
    version: str | None = None


class Versions(BaseModel):
    model_config = ConfigDict(frozen=True)

    markerflow: str
    opensim: str
    #: the algorithms' versions (pipeline.run.process.ALGORITHMS)
    algorithms: dict[str, str]
    #: what ran: ``enhancer`` (with ``auto`` resolved) and ``pose``
    models: dict[str, ModelVersion]


class RunIds(BaseModel):
    """Where the service ran it."""

    model_config = ConfigDict(frozen=True)

    trial_id: int
    run_id: int


class TrialReport(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal[2] = SCHEMA_VERSION
    trial: str
    kind: Literal["static", "dynamic"]
    status: Literal["done", "failed"]
    failed_step: str | None = None
    error_type: str | None = None
    error: str | None = None
    steps: Steps = Steps()
    #: seconds per step entry: the step's name, ``<step>:<camera>`` for a per-camera one
    seconds: dict[str, float] = {}
    versions: Versions
    #: the whole run config (pipeline.config.RunConfig.to_dict())
    config: dict[str, Any]
    #: what the run had to work with (changes no result): ``ik_workers``
    resources: dict[str, Any] = {}
    service: RunIds | None = None

    def document(self) -> dict[str, Any]:
        """The report as report.json holds it: what the steps wrote, no defaults added."""
        return self.model_dump(mode="json", exclude_unset=True)

    def step(self, name: str) -> dict[str, Any]:
        """A step's result as written (all its fields), or {} when it did not run."""
        result = getattr(self.steps, name, None)
        return {} if result is None else result.model_dump()

    def ran(self, name: str) -> Any:
        """A step's typed result; ReportError when the trial did not get that far."""
        result = getattr(self.steps, name, None)
        if result is None:
            raise ReportError(f"trial {self.trial}'s report has no {name} step ({self.status})")
        return result


def step_entry(step: str, camera: str | None = None) -> str:
    """The key of a step's seconds (and of a failed step): ``pose:cam0``, ``triangulation``."""
    return step if camera is None else f"{step}:{camera}"


def _steps(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Flat step entries (``pose:cam0``: ...) -> the Steps layout."""
    steps: dict[str, Any] = {"pose": {}}
    for key, result in results.items():
        name, _, camera = key.partition(":")
        if camera:
            steps.setdefault(name, {})[camera] = result
        else:
            steps[name] = result
    return steps


def trial_report(
    *,
    trial: str,
    kind: str,
    results: dict[str, dict[str, Any]],
    seconds: dict[str, float],
    versions: dict[str, Any],
    config: dict[str, Any],
    status: str = "done",
    failure: dict[str, str] | None = None,
    resources: dict[str, Any] | None = None,
    service: dict[str, int] | None = None,
) -> TrialReport:
    """The report from the step results by entry (``pose:<camera>``, ``triangulation``...),
    as both executors hold them; raises ReportError naming what does not fit the schema."""
    doc = {
        "schema_version": SCHEMA_VERSION,
        "trial": trial,
        "kind": kind,
        "status": status,
        **(failure or {}),
        "steps": _steps(results),
        "seconds": seconds,
        "versions": versions,
        "config": config,
        "resources": resources or {},
        "service": service,
    }
    return _validated(doc, f"trial {trial}'s report")


def report_versions(
    markerflow: str,
    algorithms: dict[str, str],
    results: dict[str, dict[str, Any]],
    enhancer: str,
    pose: str,
) -> dict[str, Any]:
    """The versions block both executors write: the enhancer that ran (the enhancement
    step's, else ``enhancer`` as asked) and the pose model asked for."""
    import opensim  # here: reading a report must not load OpenSim

    ran = results.get("enhancement") or {}
    return {
        "markerflow": markerflow,
        "opensim": opensim.__version__,
        "algorithms": dict(algorithms),
        "models": {
            "enhancer": {"name": ran.get("model", enhancer), "version": ran.get("version")},
            "pose": {"name": pose, "version": None},
        },
    }


def _validated(doc: dict[str, Any], what: str) -> TrialReport:
    try:
        return TrialReport.model_validate(doc)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ReportError(f"{what} does not fit the report schema: {problems}") from None


def upgrade(doc: dict[str, Any]) -> dict[str, Any]:
    """A report of before the schema, in the schema's layout."""
    if doc.get("schema_version") == SCHEMA_VERSION:
        return doc
    steps: dict[str, Any] = {}
    for key, result in doc.get("steps", {}).items():
        if key.startswith("pose-") and isinstance(result, dict) and "camera" in result:
            key = step_entry("pose", result["camera"])  # the worker's pose-cam<i>
        steps[key] = result
    old = doc.get("versions", {})
    models = old.get("models") or {}
    if isinstance(old.get("enhancer"), str):  # the CLI's
        ran = steps.get("enhancement", {})
        models = {
            "enhancer": {"name": old["enhancer"], "version": ran.get("version")},
            "pose": {"name": old.get("pose", "auto")},
        }
    versions = {
        "markerflow": old.get("markerflow", "unknown"),
        "opensim": old.get("opensim", "unknown"),
        "algorithms": {k: v for k, v in old.items() if isinstance(v, str)}
        | {k: v for k, v in old.get("algorithms", {}).items()},
        "models": models,
    }
    for k in ("markerflow", "opensim", "enhancer", "pose"):
        versions["algorithms"].pop(k, None)
    service = None
    if "run_id" in doc and "trial_id" in doc:
        service = {"trial_id": doc["trial_id"], "run_id": doc["run_id"]}
    failure = {k: doc[k] for k in ("failed_step", "error_type", "error") if k in doc}
    return {
        "schema_version": SCHEMA_VERSION,
        "trial": doc.get("trial", ""),
        "kind": doc.get("kind"),
        "status": doc.get("status", "done"),
        **failure,
        "steps": _steps(steps),
        "seconds": doc.get("seconds", {}),
        "versions": versions,
        "config": doc.get("config", {}),
        "resources": doc.get("resources", {}),
        "service": service,
    }


def read_report(source: Path | dict[str, Any]) -> TrialReport:
    """A report.json (or its parsed document), of this schema or an earlier one."""
    if isinstance(source, Path):
        try:
            doc = json.loads(source.read_text())
        except (OSError, ValueError) as exc:
            raise ReportError(f"{source}: not a readable report ({exc})") from None
        what = str(source)
    else:
        doc, what = source, "the report"
    if not isinstance(doc, dict):
        raise ReportError(f"{what} is not a JSON object")
    return _validated(upgrade(doc), what)


def report_json_schema() -> dict[str, Any]:
    return TrialReport.model_json_schema()


__all__ = [
    "SCHEMA_VERSION",
    "ReportError",
    "Steps",
    "TrialReport",
    "TriangulationResult",
    "UncertaintyResult",
    "DynamicsResult",
    "read_report",
    "report_versions",
    "step_entry",
    "trial_report",
    "upgrade",
]
