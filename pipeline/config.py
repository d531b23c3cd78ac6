"""One run's whole config, frozen: what ``process.py`` runs, what a Run stores, what it hashes.

Every setting that can change a result sits in a sub-config, most of them the stage's own
(``FilterConfig``, ``SyncConfig``, ``EnhancerConfig``, ..., in pipeline.stage_configs).
:data:`LIMITS` is the one place that bounds a field; :meth:`RunConfig.from_dict` is the one
validator of a whole document (the API's overrides schema is generated from the same fields
and limits, the worker reloads a stored run with it), and :meth:`RunConfig.to_dict` gives
back the document it reads.
``ik_workers`` is a resource (how many processes), not a setting: it is neither stored nor
hashed, and results do not depend on it.
"""

from __future__ import annotations

import math
import types
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from functools import cache
from typing import Any, Literal, NamedTuple, get_args, get_origin, get_type_hints

from pipeline.config_limits import LIMITS, Limits
from pipeline.errors import ConfigError, PipelineError
from pipeline.parallel import default_workers
from pipeline.stage_configs import (
    CalibrationConfig,
    DynamicsConfig,
    EnhancerConfig,
    FilterConfig,
    IKConfig,
    ScalingConfig,
    SyncConfig,
    UncertaintyConfig,
    ViewAgreementConfig,
)

#: Triangulation needs two views.
MIN_CAMERAS = 2


@dataclass(frozen=True)
class PoseChoice:
    #: "auto" (the registered pose model; with several, the manifest's ``default_pose``,
    #: see pipeline.pose.cards.get_pose_model), "stub" (the colored-disk detector for synthetic
    #: test videos) or a registered pose model's name.
    model: str = "auto"


@dataclass(frozen=True)
class CameraSelection:
    #: The cameras a run uses, in calibration order; empty: every calibrated camera.
    cameras: tuple[str, ...] = ()


@dataclass(frozen=True)
class TriangulationConfig:
    min_confidence: float = 0.2
    max_reproj_px: float = 15.0
    views: ViewAgreementConfig = field(default_factory=ViewAgreementConfig)


@dataclass(frozen=True)
class RunConfig:
    """Everything that changes a result; stored whole with every run and report."""

    pose: PoseChoice = field(default_factory=PoseChoice)
    selection: CameraSelection = field(default_factory=CameraSelection)
    sync: SyncConfig = field(default_factory=SyncConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    triangulation: TriangulationConfig = field(default_factory=TriangulationConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    enhancer: EnhancerConfig = field(default_factory=EnhancerConfig)
    scaling: ScalingConfig = field(default_factory=ScalingConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    uncertainty: UncertaintyConfig = field(default_factory=UncertaintyConfig)
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    #: Processes for IK (a trial cut into chunks) and for the dynamic trials of a session; one
    #: per core by default. A resource: not stored, not hashed, not in ``to_dict``.
    ik_workers: int = field(default_factory=default_workers, metadata={"stored": False})

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> RunConfig:
        """The config of ``doc`` (keys left out take their default); ConfigError naming the
        key path of an unknown key, a wrong type or a value out of its limits."""
        return _build(cls, doc, "")

    def to_dict(self) -> dict[str, Any]:
        """The stored document (JSON types only); ``from_dict(c.to_dict()) == c`` but for
        ``ik_workers``."""
        return _plain(self)


class FieldSpec(NamedTuple):
    """One stored field of a config dataclass: its name, key path, resolved type and default."""

    name: str
    path: str
    type: Any
    default: Any
    limits: Limits


@cache
def _type_hints(cls: type) -> dict[str, Any]:
    # Resolving the string annotations compiles each one: once per class, not per config read
    # (every task reads its run's config back).
    return get_type_hints(cls)


def field_specs(cls: type, prefix: str = "") -> Iterator[FieldSpec]:
    """The stored fields of ``cls`` (a config dataclass), in order."""
    hints = _type_hints(cls)
    for f in fields(cls):
        if not f.metadata.get("stored", True):
            continue
        path = f"{prefix}{f.name}"
        default = f.default_factory() if f.default is MISSING else f.default  # type: ignore[misc]
        yield FieldSpec(f.name, path, hints[f.name], default, LIMITS.get(path, Limits()))


def default_of(path: str) -> Any:
    """The default value at a key path, e.g. ``default_of("filter.cutoff_hz")`` -> 12.0."""
    value: Any = RunConfig()
    for part in path.split("."):
        value = getattr(value, part)
    return value


def help_text(path: str, what: str | None = None) -> str:
    """``what`` (or the field's description) with its limits, for a CLI option's help."""
    limits = LIMITS.get(path, Limits())
    text = what or limits.description or path
    return f"{text} ({limits.text()})" if limits.text() else text


def select_cameras(calibrated: Sequence[str], wanted: Sequence[str]) -> tuple[str, ...]:
    """The cameras a run uses: ``wanted`` (empty: all) in calibration order. ConfigError
    (path ``selection.cameras``) for a camera not calibrated or fewer than two."""
    path = "selection.cameras"
    if not calibrated:
        raise ConfigError("calibration", "the session has no calibration")
    unknown = sorted(set(wanted) - set(calibrated))
    if unknown:
        raise ConfigError(
            path, f"unknown camera(s) {unknown}; this session's cameras are {list(calibrated)}"
        )
    chosen = tuple(c for c in calibrated if not wanted or c in set(wanted))
    if len(chosen) < MIN_CAMERAS:
        raise ConfigError(
            path,
            f"at least {MIN_CAMERAS} cameras are needed to triangulate, got {list(chosen)}",
        )
    return chosen


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _build(cls: type, doc: Any, path: str) -> Any:
    if not isinstance(doc, Mapping):
        raise ConfigError(path, f"must be an object, got {_kind(doc)}")
    specs = {s.name: s for s in field_specs(cls, f"{path}." if path else "")}
    for key in doc:
        if key not in specs:
            raise ConfigError(
                _join(path, str(key)),
                f"unknown setting; {path or 'the config'} takes {', '.join(specs)}",
            )
    kwargs = {name: _value(specs[name], doc[name]) for name in doc}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except PipelineError as exc:  # a sub-config's own invariant (e.g. an odd filter order)
        raise ConfigError(path, str(exc)) from exc


def _kind(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def _value(spec: FieldSpec, value: Any) -> Any:
    out = _typed(spec.type, value, spec.path)
    if isinstance(out, int | float) and not isinstance(out, bool) and not spec.limits.check(out):
        raise ConfigError(spec.path, f"must be {spec.limits.text()}, got {out!r}")
    return out


def _typed(tp: Any, value: Any, path: str) -> Any:
    origin, args = get_origin(tp), get_args(tp)
    if is_dataclass(tp):
        return _build(tp, value, path)  # type: ignore[arg-type]
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        arms = [a for a in args if a is not type(None)]
        for arm in arms[:-1]:  # e.g. float | Literal["auto"]: the first arm that reads it
            try:
                return _typed(arm, value, path)
            except ConfigError:
                continue
        try:
            return _typed(arms[-1], value, path)
        except ConfigError:
            if len(arms) == 1:
                raise
            raise ConfigError(path, f"must be {_arms_text(arms)}, got {value!r}") from None
    if origin is Literal:
        if value not in args:
            raise ConfigError(path, f"must be one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(path, f"must be a list, got {_kind(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_typed(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"must have {len(args)} items, got {len(value)}")
        return tuple(
            _typed(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"must be true or false, got {_kind(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"must be an integer, got {_kind(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(path, f"must be a number, got {_kind(value)}")
        if not math.isfinite(value):
            raise ConfigError(path, f"must be a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"must be a string, got {_kind(value)}")
        return value
    raise ConfigError(path, f"has a type the config cannot read: {tp!r}")


def _arms_text(arms: list[Any]) -> str:
    names = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
    words = [
        " or ".join(map(repr, get_args(a))) if get_origin(a) is Literal else names.get(a, str(a))
        for a in arms
    ]
    return " or ".join(words)


def _plain(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return {s.name: _plain(getattr(value, s.name)) for s in field_specs(type(value))}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value
