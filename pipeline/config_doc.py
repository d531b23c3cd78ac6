"""The run-configuration reference (docs/configuration.md), rendered from the config itself.

Every row comes from :class:`pipeline.config.RunConfig`: the key paths and types from
:func:`pipeline.config.field_specs`, the defaults from the dataclasses, the bounds and
descriptions from :data:`pipeline.config_limits.LIMITS`, and the ``#:`` comments and docstrings
from the config classes' source. Nothing is written by hand, so the page cannot drift;
``tests/pipeline/test_config_doc.py`` fails when the committed page differs.

    python -m pipeline.config_doc            # rewrite docs/configuration.md
    python -m pipeline.config_doc --check    # exit 1 if it is stale
"""

from __future__ import annotations

import argparse
import inspect
import json
import re
import sys
import types
import typing
from collections.abc import Iterator
from dataclasses import is_dataclass
from functools import cache
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pipeline.config import FieldSpec, Limits, RunConfig, field_specs
from pipeline.io.atomic import write_text_atomic

#: Where the page lives.
DOC_PATH = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"
REGENERATE = "python -m pipeline.config_doc"

INTRO = f"""\
# Run configuration

<!-- Generated from pipeline/config.py, config_limits.py and stage_configs.py by `{REGENERATE}`;
do not edit by hand: tests/pipeline/test_config_doc.py fails when this page is stale. -->

A run is one frozen, nested `pipeline.config.RunConfig`. This page lists every field it
stores: its key path, JSON type, default, bounds and what it means. The same key path names
a field everywhere:

- REST: the body of `POST /api/v1/trials/{{id}}/process` (or `/sessions/{{id}}/process`) is
  the fields that differ from the defaults, nested as here:
  `{{"filter": {{"cutoff_hz": 8}}, "enhancer": {{"model": "opencap-v0.3"}}}}`. The API's
  overrides schema (in its OpenAPI spec at `/docs`) is generated from the same fields and
  bounds.
- The database and `report.json`: the whole resolved document, under these keys
  (`Run.settings`, `report.json`'s `config`).
- The command line: `markerflow process` sets `pose.model` (`--pose`), `enhancer.model`
  (`--enhancer`), `filter.cutoff_hz` (`--cutoff-hz`), `selection.cameras` (`--cameras`) and
  `sync.method` (`--sync`; default: `session.json`'s `sync`); its help shows these bounds.

`RunConfig.from_dict` validates a whole document once: an unknown key, a wrong type or a
value outside its bounds is refused with its key path. `ik_workers` (processes for IK) is a
resource, not a setting: it changes no result and is neither stored nor hashed. How the
config flows through the API, the worker and the pipeline is in
[architecture.md](architecture.md#the-run-config); the `uncertainty` section's method is in
[uncertainty.md](uncertainty.md).
"""


def render() -> str:
    """The whole page, Markdown, ending in one newline."""
    parts = [INTRO, "## The tree\n", "```text\n" + "\n".join(_tree(RunConfig)) + "\n```\n"]
    for spec in field_specs(RunConfig):
        parts.extend(_sections(spec, level=2))
    return "\n".join(parts).rstrip("\n") + "\n"


def _tree(cls: type, prefix: str = "") -> Iterator[str]:
    if not prefix:
        yield cls.__name__
    specs = [s for s in field_specs(cls) if is_dataclass(s.type)]
    width = max((len(s.name) for s in specs), default=0)
    for i, spec in enumerate(specs):
        last = i == len(specs) - 1
        yield f"{prefix}{'└── ' if last else '├── '}{spec.name.ljust(width)}  {spec.type.__name__}"
        yield from _tree(spec.type, prefix + ("    " if last else "│   "))


def _sections(spec: FieldSpec, level: int) -> Iterator[str]:
    """The section of one sub-config (``spec.type`` a dataclass), then its own sub-configs."""
    cls = spec.type
    yield f"{'#' * level} {spec.path}\n"
    doc = _docstring(cls)
    yield f"`{cls.__name__}`" + (f": {doc}\n" if doc else "\n")
    rows = ["| key | type | default | bounds | description |", "|---|---|---|---|---|"]
    nested: list[FieldSpec] = []
    comments = _field_comments(cls)
    for sub in field_specs(cls, f"{spec.path}."):
        if is_dataclass(sub.type):
            nested.append(sub)
            rows.append(f"| `{sub.path}` | object | see [{sub.path}](#{_anchor(sub.path)}) | | |")
            continue
        text = _description(sub.limits.description, comments.get(sub.name))
        cells = [f"`{sub.path}`", _type(sub.type), _default(sub.default), _bounds(sub.limits)]
        rows.append("| " + " | ".join([*cells, _markdown(text)]).replace("\n", " ") + " |")
    yield "\n".join(rows) + "\n"
    for sub in nested:
        yield from _sections(sub, level + 1)


def _description(limits: str | None, comment: str | None) -> str:
    """The bounds table's description and the field's comment, the comment alone where it
    already says most of what the description does (most words shared)."""
    if limits and comment:
        words = set(re.findall(r"\w+", limits.lower()))
        shared = words & set(re.findall(r"\w+", comment.lower()))
        parts = [comment] if len(shared) >= 0.6 * len(words) else [limits, comment]
    else:
        parts = [p for p in (limits, comment) if p]
    text = ". ".join(p.strip().rstrip(".") for p in parts)
    return f"{text[:1].upper()}{text[1:]}." if text else ""


def _anchor(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation but ``-``/``_`` dropped."""
    return re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def _type(tp: Any) -> str:
    origin, args = get_origin(tp), get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [_type(a) for a in args if a is not type(None)]
        return " or ".join([*inner, "null"] if type(None) in args else inner)
    if origin is Literal:
        return " \\| ".join(f'`"{a}"`' for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type(args[0])}"
        return "[" + ", ".join(_type(a) for a in args) + "]"
    names = {bool: "boolean", int: "integer", float: "number", str: "string"}
    if tp in names:
        return names[tp]
    raise TypeError(f"config_doc: no JSON name for {tp!r}; add it to _type")


def _default(value: Any) -> str:
    plain = json.loads(json.dumps(value))  # tuples as lists, as the stored document has them
    return "`" + json.dumps(plain).replace("|", "\\|") + "`"


def _number(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else f"{v:g}"


def _bounds(limits: Limits) -> str:
    pairs = ((">", limits.gt), (">=", limits.ge), ("<", limits.lt), ("<=", limits.le))
    return " and ".join(f"{op} {_number(v)}" for op, v in pairs if v is not None)


def _markdown(text: str) -> str:
    """Docstring markup (reST's double backticks, ``:data:`X```) as Markdown; pipes escaped."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`").replace("|", "\\|")


def _docstring(cls: type) -> str:
    doc = cls.__doc__ or ""
    # A dataclass without a docstring gets its signature as one; that says nothing new.
    if not doc or doc.startswith(f"{cls.__name__}("):
        return ""
    return _markdown(" ".join(inspect.cleandoc(doc).split()))


@cache
def _field_comments(cls: type) -> dict[str, str]:
    """The ``#:`` comment lines right above each field of ``cls``, joined, by field name."""
    out: dict[str, str] = {}
    pending: list[str] = []
    for line in inspect.getsource(cls).splitlines()[1:]:
        stripped = line.strip()
        if stripped.startswith("#:"):
            pending.append(stripped[2:].strip())
            continue
        field = re.match(r"(\w+)\s*:", stripped)
        if field and pending:
            out[field.group(1)] = _markdown(" ".join(pending))
        pending = []
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=f"python -m {__spec__.name if __spec__ else __name__}")
    parser.add_argument("--output", type=Path, default=DOC_PATH, help="default: %(default)s")
    parser.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if the file is stale"
    )
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        current = args.output.read_text() if args.output.is_file() else ""
        if current != text:
            print(f"{args.output} is stale; regenerate it with `{REGENERATE}`", file=sys.stderr)
            return 1
        return 0
    write_text_atomic(args.output, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
