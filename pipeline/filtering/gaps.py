"""Runs of valid samples, and filling of short gaps in time series."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from pipeline.stage_configs import GapMethod


def find_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(T,)`` bool -> ``[(start, stop), ...]`` half-open runs where ``mask`` is True."""
    if mask.ndim != 1:
        raise ValueError(f"mask must be 1-D, got shape {mask.shape}")
    padded = np.concatenate([[False], mask.astype(bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def fill_short_gaps(
    values: np.ndarray, max_gap_frames: int, method: GapMethod = "cubic"
) -> tuple[np.ndarray, np.ndarray]:
    """Fill interior NaN gaps of at most ``max_gap_frames`` samples, per column.

    ``cubic`` (a spline through every valid sample) follows peaks; ``pchip`` never
    overshoots but flattens extrema inside a gap.

    values: ``(T, N)``. Returns ``(filled (T, N), was_filled (T, N) bool)``. Gaps touching
    either end and longer gaps stay NaN: extrapolating would invent data.
    """
    if values.ndim != 2:
        raise ValueError(f"values must be (T, N), got shape {values.shape}")
    out = values.astype(float, copy=True)
    filled = np.zeros(values.shape, dtype=bool)
    if max_gap_frames <= 0:
        return out, filled
    frames = np.arange(values.shape[0])
    for col in range(values.shape[1]):
        finite = np.isfinite(out[:, col])
        if finite.all() or finite.sum() < 2:
            continue
        short = [
            (a, b)
            for a, b in find_runs(~finite)
            if a > 0 and b < len(finite) and b - a <= max_gap_frames
        ]
        if not short:
            continue
        kind = CubicSpline if method == "cubic" else PchipInterpolator
        interp = kind(frames[finite], out[finite, col], extrapolate=False)
        for a, b in short:
            out[a:b, col] = interp(frames[a:b])
            filled[a:b, col] = True
    return out, filled
