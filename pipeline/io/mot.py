"""OpenSim .mot/.sto coordinate files (rotations in degrees, translations in metres)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import MotFormatError
from pipeline.io.atomic import write_text_atomic
from pipeline.trajectories import Coordinates


def write_mot(path: Path | str, coords: Coordinates, name: str = "Coordinates") -> Path:
    """Write ``coords`` with ``inDegrees=yes``; atomically (temp file, then rename)."""
    path = Path(path)
    n_rows, n_cols = coords.values.shape
    lines = [
        name,
        "version=1",
        f"nRows={n_rows}",
        f"nColumns={n_cols + 1}",
        "inDegrees=yes",
        "endheader",
        "time\t" + "\t".join(coords.names),
    ]
    for t, row in zip(coords.times, coords.values, strict=True):
        lines.append(f"{t:.6f}\t" + "\t".join(f"{v:.8f}" for v in row))
    return write_text_atomic(path, "\n".join(lines) + "\n")


def read_mot(path: Path | str, rotational: tuple[str, ...] | None = None) -> Coordinates:
    """Read a .mot/.sto. If the file says ``inDegrees=no``, the columns in ``rotational``
    (default: every column whose name does not end in _tx/_ty/_tz) are converted to degrees.
    """
    path = Path(path)
    lines = path.read_text().splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise MotFormatError(f"{path}: no 'endheader' line; not an OpenSim .mot/.sto") from None
    in_degrees = True
    for line in lines[:end]:
        key, _, value = line.partition("=")
        if key.strip() == "inDegrees":
            in_degrees = value.strip().lower() == "yes"
    columns = lines[end + 1].split("\t") if end + 1 < len(lines) else []
    if not columns or columns[0].strip() != "time":
        raise MotFormatError(f"{path}: the line after endheader must start with 'time'")
    names = tuple(c.strip() for c in columns[1:])
    try:
        data = np.array(
            [[float(c) for c in line.split()] for line in lines[end + 2 :] if line.strip()],
            dtype=float,
        )
    except ValueError as exc:
        raise MotFormatError(f"{path}: not a number in the data ({exc})") from exc
    if data.ndim != 2 or data.shape[1] != len(names) + 1:
        raise MotFormatError(f"{path}: rows do not have {len(names) + 1} columns")
    values = data[:, 1:].copy()
    if not in_degrees:
        rot = rotational or tuple(n for n in names if not n.endswith(("_tx", "_ty", "_tz")))
        for i, n in enumerate(names):
            if n in rot:
                values[:, i] = np.degrees(values[:, i])
    return Coordinates(names, values, data[:, 0])
