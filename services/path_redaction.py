"""Absolute server paths out of what users see (run errors, report.json): the data,
artifact and model folders become `<data>`, `<artifacts>`, `<models>`, and any other
absolute path is cut to its last component. The full text goes to the log instead."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from services.settings import Settings

# An absolute POSIX path of two or more components, not inside a URL or a word.
_ABSOLUTE = re.compile(r"(?<![\w.:/~>-])/(?:[^\s/'\"(),;:]+/)+([^\s/'\"(),;:]*)")


def _roots(settings: Settings) -> list[tuple[str, str]]:
    from models.registry import LOCAL_ROOT, assets_root

    roots = [
        (str(settings.artifacts_dir), "<artifacts>"),
        (str(settings.data_dir), "<data>"),
        (str(Path(assets_root()).resolve()), "<models>"),
        (str(LOCAL_ROOT.resolve()), "<models>"),
        (str(LOCAL_ROOT.resolve().parent), "<markerflow>"),
    ]
    # Longest first, so the artifacts folder inside the data folder keeps its own name.
    return sorted(roots, key=lambda r: -len(r[0]))


def _redact(text: str, roots: list[tuple[str, str]]) -> str:
    for root, label in roots:
        text = text.replace(root, label)
    return _ABSOLUTE.sub(lambda m: m.group(1) or "<path>", text)


def redact_paths(text: str, settings: Settings) -> str:
    return _redact(text, _roots(settings))


def redact_tree(value: Any, settings: Settings) -> Any:
    """`value` (JSON-like) with every string redacted."""
    return _redact_tree(value, _roots(settings))  # the roots resolved once, not per string


def _redact_tree(value: Any, roots: list[tuple[str, str]]) -> Any:
    if isinstance(value, str):
        return _redact(value, roots)
    if isinstance(value, dict):
        return {k: _redact_tree(v, roots) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_redact_tree(v, roots) for v in value]
    return value
