"""OpenSim .trc marker files: read (m or mm) and write (m or mm).

Missing samples are written as ``NaN``: OpenSim rejects a row whose last cells are empty.
On reading, empty fields and ``NaN`` both become NaN.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pipeline.errors import TrcFormatError
from pipeline.io.atomic import write_text_atomic
from pipeline.trajectories import MarkerTrajectories

_SCALE_TO_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


def write_trc(path: Path | str, traj: MarkerTrajectories, units: str = "m") -> Path:
    """Write ``traj`` (metres) as a .trc in ``units``; atomically (temp file, then rename)."""
    if units not in _SCALE_TO_M:
        raise TrcFormatError(f"units must be one of {sorted(_SCALE_TO_M)}, got {units!r}")
    path = Path(path)
    n_frames, n_markers = traj.positions.shape[:2]
    rate = f"{traj.rate_hz:.6g}"
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t{n_frames}\t{n_markers}\t{units}\t{rate}\t1\t{n_frames}",
        "Frame#\tTime\t" + "\t\t\t".join(traj.names) + "\t\t",
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n_markers + 1)),
        "",
    ]
    data = traj.positions.reshape(n_frames, -1) / _SCALE_TO_M[units]
    for i in range(n_frames):
        cells = ["NaN" if math.isnan(v) else f"{v:.6f}" for v in data[i]]
        lines.append(f"{i + 1}\t{traj.times[i]:.6f}\t" + "\t".join(cells))
    return write_text_atomic(path, "\n".join(lines) + "\n")


def read_trc(path: Path | str) -> MarkerTrajectories:
    """Read a .trc; positions are converted to metres. Empty or NaN fields become NaN."""
    path = Path(path)
    try:
        raw = path.read_text().splitlines()
    except UnicodeDecodeError as exc:
        raise TrcFormatError(f"{path}: not a text .trc file ({exc})") from exc
    if len(raw) < 5 or not raw[0].startswith("PathFileType"):
        raise TrcFormatError(f"{path}: not a .trc file (first line must start with PathFileType)")
    keys = raw[1].split("\t")
    values = raw[2].split("\t")
    header = dict(zip(keys, values, strict=False))
    units = header.get("Units", "m").strip()
    if units not in _SCALE_TO_M:
        raise TrcFormatError(f"{path}: unsupported Units {units!r} (use m, cm or mm)")
    try:
        rate = float(header["DataRate"])
    except (KeyError, ValueError) as exc:
        raise TrcFormatError(f"{path}: line 3 has no valid DataRate") from exc
    names = tuple(n.strip() for n in raw[3].split("\t")[2:] if n.strip())
    if not names:
        raise TrcFormatError(f"{path}: line 4 names no markers")
    width = 2 + 3 * len(names)
    times, rows = [], []
    for lineno, line in enumerate(raw[5:], start=6):
        if not line.strip():
            continue
        cells = line.split("\t")
        cells += [""] * (width - len(cells))
        try:
            times.append(float(cells[1]))
            rows.append([float(c) if c.strip() else np.nan for c in cells[2:width]])
        except ValueError as exc:
            raise TrcFormatError(f"{path}:{lineno}: not a number ({exc})") from exc
    if not rows:
        raise TrcFormatError(f"{path}: has a header but no frames")
    pos = np.asarray(rows, dtype=float).reshape(len(rows), len(names), 3) * _SCALE_TO_M[units]
    return MarkerTrajectories(names, pos, rate, np.asarray(times))
