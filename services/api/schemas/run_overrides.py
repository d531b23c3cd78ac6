"""The run-overrides schema, generated from `pipeline.config.RunConfig`: one optional field per
config field, nested as the config is, with the limits of `pipeline.config_limits.LIMITS` (so the
OpenAPI schema shows the bounds the pipeline enforces). Left out: the default.

A null value is the same as leaving the field out, except for the fields whose config takes
null itself (`scaling.static_window.smoothing_cutoff_hz`: no smoothing). Overrides are merged
onto the defaults and the whole document is validated once, by `RunConfig.from_dict`
(services.api.processing).
"""

from __future__ import annotations

import types
import typing
from dataclasses import is_dataclass
from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    create_model,
    model_validator,
)
from pydantic_core import PydanticCustomError

from pipeline.config import RunConfig, field_specs
from services.api.schemas.common import INTEGRAL, Integer, Number, Text

MAX_TEXT = 200
#: The flat names runs took before the config was nested, and where each one lives now.
FLAT_NAMES = {
    "filter_cutoff_hz": "filter.cutoff_hz",
    "cameras": "selection.cameras",
    "enhancer": "enhancer.model",
    "pose": "pose.model",
}


def _model_name(path: str) -> str:
    return "RunOverrides" + "".join(p.title().replace("_", "") for p in path.split(".") if p)


def _annotation(tp: Any, path: str, bounds: dict[str, float] | None = None) -> Any:
    """The override's type; `bounds` (a number's limits) sit on the number itself, since
    pydantic cannot put them on a union (nor after a validator)."""
    origin, args = get_origin(tp), get_args(tp)
    if is_dataclass(tp):
        return overrides_model(tp, path)  # type: ignore[arg-type]
    if origin in (typing.Union, types.UnionType):
        arms = [_annotation(a, path, bounds) for a in args if a is not type(None)]
        union = arms[0]
        for arm in arms[1:]:  # e.g. float | Literal["auto"]
            union = union | arm
        return union | None
    if origin is Literal:
        return tp
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return list[_annotation(args[0], path)]  # type: ignore[misc]
        return tuple[tuple(_annotation(a, path) for a in args)]  # type: ignore[misc]
    simple = {
        bool: StrictBool,
        int: Integer,
        float: Number,
        str: Annotated[Text, Field(max_length=MAX_TEXT)],
    }
    if tp is int and bounds:
        return Annotated[int, Field(strict=True, **bounds), INTEGRAL]
    if tp in simple:
        return Annotated[simple[tp], Field(**bounds)] if bounds else simple[tp]
    raise TypeError(f"{path}: no schema for {tp!r}")


def _nullable(tp: Any) -> bool:
    return get_origin(tp) in (typing.Union, types.UnionType) and type(None) in get_args(tp)


def _dropping_nulls(names: frozenset[str]) -> Any:
    """A before-validator that takes null for these fields as left out (their default)."""

    def drop(data: Any) -> Any:
        if isinstance(data, dict):
            return {k: v for k, v in data.items() if not (v is None and k in names)}
        return data

    return model_validator(mode="before")(drop)


def overrides_model(cls: type, path: str = "") -> type[BaseModel]:
    """A pydantic model of ``cls``'s stored fields, every one optional, unknown keys refused.
    null means left out, except where the config itself takes null."""
    defs: dict[str, Any] = {}
    default_when_null: set[str] = set()
    for spec in field_specs(cls, f"{path}." if path else ""):
        lim = spec.limits
        bounds = {
            k: getattr(lim, k) for k in ("gt", "ge", "lt", "le") if getattr(lim, k) is not None
        }
        description = lim.description
        if not _nullable(spec.type):
            default_when_null.add(spec.name)
            description = "; ".join(filter(None, [description, "null: the default"]))
        field = Field(default=None, description=description)
        defs[spec.name] = (_annotation(spec.type, spec.path, bounds) | None, field)
    config = ConfigDict(extra="forbid")
    validators = {"_nulls": _dropping_nulls(frozenset(default_when_null))}
    return create_model(_model_name(path), __config__=config, __validators__=validators, **defs)


def _refuse_flat_names(data: Any) -> Any:
    if isinstance(data, dict):
        for old, new in FLAT_NAMES.items():
            # null is the spec's "left out" for every field, these included.
            if data.get(old) is not None and not isinstance(data[old], dict):
                head, leaf = new.split(".")
                raise PydanticCustomError(
                    "flat_name",
                    "{old} is now {new}: send {example}",
                    {"old": old, "new": new, "example": f'{{"{head}": {{"{leaf}": ...}}}}'},
                )
    return data


def run_overrides_model() -> type[BaseModel]:
    base = overrides_model(RunConfig)

    class RunOverrides(base):  # type: ignore[misc, valid-type]
        """Settings that differ from the defaults, nested as the run's config is; anything left
        out takes the default."""

        model_config = ConfigDict(extra="forbid", title="RunOverrides")
        _flat = model_validator(mode="before")(_refuse_flat_names)

    return RunOverrides
