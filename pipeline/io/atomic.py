"""Atomic file writes: a reader sees the old file or the whole new one, never a half-written one.

Every writer in markerflow writes to a temporary name beside the target and renames it into place
(``os.replace`` is atomic on one file system). The temporary name keeps the target's suffix, so
writers that infer a format from it (``np.savez``, OpenCV's video writer) write the right one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def temporary_name(path: Path) -> Path:
    """A hidden name beside ``path``, unique to this process, with the same suffix."""
    return path.with_name(f".{path.stem}.{os.getpid()}.part{path.suffix}")


@contextmanager
def atomic_path(path: Path | str, *, parents: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on failure it goes."""
    path = Path(path)
    if parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path | str, text: str) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def write_json_atomic(path: Path | str, doc: Any, *, indent: int | None = 2) -> Path:
    """JSON with a final newline; numpy scalars and other numbers go through ``float``."""
    return write_text_atomic(path, json.dumps(doc, indent=indent, default=float) + "\n")
