"""Gap filling and zero-phase low-pass filtering of 3D marker trajectories.

Filter: Butterworth low-pass run forwards and backwards (``scipy.signal.sosfiltfilt``).
``order`` is the *effective* order: a Butterworth of ``order // 2`` is designed and the
double pass squares its magnitude response, as OpenCap and Pose2Sim do
(``butter(order / 2, ...)`` + filtfilt). The gain at ``cutoff_hz`` is therefore 0.5 (-6 dB),
not -3 dB; no cutoff correction is applied. A cutoff at or above Nyquist is clipped to
0.99 x Nyquist (OpenCap's choice) and the result says so.

Gaps: a marker is missing in a frame when any coordinate is NaN. Interior gaps of at most
``max_gap_s`` are interpolated through all of that marker's valid samples; gaps touching
the start or end of the trial, and longer gaps, stay NaN. Each run of valid samples is then
filtered on its own; runs too short for filtfilt's edge padding are left as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.signal import butter, sosfiltfilt

from pipeline.errors import FilteringError, InputShapeError
from pipeline.filtering.gaps import fill_short_gaps, find_runs
from pipeline.stage_configs import FilterConfig, GapMethod


class Gap(NamedTuple):
    """Missing frames ``[start_frame, stop_frame)`` of one marker; ``filled`` if interpolated."""

    marker_index: int
    start_frame: int
    stop_frame: int
    filled: bool


class Segment(NamedTuple):
    """Valid frames ``[start_frame, stop_frame)`` of one marker."""

    marker_index: int
    start_frame: int
    stop_frame: int


@dataclass(frozen=True, eq=False)
class FilterResult:
    """positions ``(T, M, 3)``; ``unfiltered``: valid runs too short to filter (left as is);
    ``cutoff_hz``: the cutoff applied, below ``config.cutoff_hz`` when ``cutoff_clipped``."""

    positions: np.ndarray
    gaps: list[Gap]
    unfiltered: list[Segment]
    cutoff_hz: float
    cutoff_clipped: bool
    config: FilterConfig


def _fill_gaps(
    positions: np.ndarray, max_gap_frames: int, method: GapMethod
) -> tuple[np.ndarray, list[Gap]]:
    """``(T, M, 3)`` -> filled copy and every gap found, marker by marker."""
    T, M, _ = positions.shape
    missing = np.any(np.isnan(positions), axis=2)
    out = positions.copy()
    out[missing] = np.nan  # a partly-NaN point is missing as a whole
    flat, was_filled = fill_short_gaps(out.reshape(T, M * 3), max_gap_frames, method)
    # Whole points are missing, so a marker's x, y and z columns share their gaps.
    filled = was_filled.reshape(T, M, 3)[:, :, 0]
    gaps = [
        Gap(int(m), a, b, bool(filled[a, m]))
        for m in np.flatnonzero(missing.any(axis=0))
        for a, b in find_runs(missing[:, m])
    ]
    return flat.reshape(T, M, 3), gaps


def filter_trajectories(
    positions: np.ndarray, rate_hz: float, config: FilterConfig | None = None
) -> FilterResult:
    """Fill short gaps, then zero-phase low-pass: ``(T, M, 3) -> (T, M, 3)``, NaN = missing."""
    config = config or FilterConfig()
    pos = np.asarray(positions, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise InputShapeError(f"positions must be (T, M, 3), got {pos.shape}")
    if not rate_hz > 0:
        raise FilteringError(f"rate_hz must be positive, got {rate_hz}")
    if np.isinf(pos).any():
        raise FilteringError("positions contain inf; mark missing samples with NaN")

    nyquist = rate_hz / 2.0
    clipped = config.cutoff_hz >= nyquist
    cutoff = 0.99 * nyquist if clipped else config.cutoff_hz
    sos = butter(config.order // 2, cutoff / nyquist, btype="low", output="sos")
    # sosfiltfilt's default padding; shorter runs cannot be filtered.
    padlen = 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))

    max_gap_frames = int(np.floor(config.max_gap_s * rate_hz + 1e-9))
    out, gaps = _fill_gaps(pos, max_gap_frames, config.method)
    missing = np.isnan(out[:, :, 0])
    unfiltered: list[Segment] = []

    complete = ~missing.any(axis=0)  # the common case: whole trial valid, filter together
    if complete.any():
        if out.shape[0] > padlen:
            out[:, complete] = sosfiltfilt(sos, out[:, complete], axis=0)
        else:
            unfiltered += [Segment(int(m), 0, out.shape[0]) for m in np.flatnonzero(complete)]
    for m in np.flatnonzero(~complete):
        for a, b in find_runs(~missing[:, m]):
            if b - a > padlen:
                out[a:b, m] = sosfiltfilt(sos, out[a:b, m], axis=0)
            else:
                unfiltered.append(Segment(int(m), a, b))
    return FilterResult(out, gaps, unfiltered, float(cutoff), bool(clipped), config)
