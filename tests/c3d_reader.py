"""The second C3D reader of the tests: the `c3d` package, independent of ezc3d, which writes."""

from __future__ import annotations

import warnings
from pathlib import Path

import c3d
import numpy as np


def read_back(path: Path) -> tuple[tuple[str, ...], float, float, np.ndarray, np.ndarray, str]:
    """Labels, rate, start time (s), ``(T, M, 3)`` points in the file's units, ``(T, M)``
    residuals (-1: an invalid point) and POINT:UNITS, as the `c3d` package reads them."""
    with path.open("rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "No analog data found in file."
        reader = c3d.Reader(handle)
        labels = tuple(str(lab).strip() for lab in reader.point_labels)
        units = reader.get("POINT:UNITS").string_value.strip()
        start_s = (reader.first_frame - 1) / reader.point_rate  # C3D frames count from 1
        frames = np.stack([points for _, points, _ in reader.read_frames()])  # (T, M, 5)
    return labels, float(reader.point_rate), start_s, frames[..., :3], frames[..., 3], units


def screen_axis(path: Path, axis: str) -> str:
    """POINT:X_SCREEN or POINT:Y_SCREEN (``axis``: "X" or "Y"), e.g. "+Y"."""
    with path.open("rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return c3d.Reader(handle).get(f"POINT:{axis}_SCREEN").string_value.strip()
