"""Find the stillest stretch of a static trial, for scaling.

As in OpenCap (``getScaleTimeRange`` with ``removeRoot=True``, relaxed step by step in its
``main.py``): markers are expressed relative to the root so that slow sway of the whole body
does not count as motion; a window qualifies when every marker stays within a threshold over
it. The search starts strict and relaxes: for each threshold (3, 4, ... 15 mm) it tries window
lengths from 1.0 s down to 0.5 s in 0.1 s steps, and the first (threshold, length) that any
window meets wins; among those windows, the stillest one is returned.

Motion of a marker over a window is the diagonal of its bounding box (mm), i.e. the norm of
its per-axis ranges. A marker with any NaN inside a window is ignored for that window, but a
window must have at least ``min_marker_fraction`` of the trial's markers fully visible.

A static trial shorter than the shortest window (a 12-frame, 0.2 s trial from a lab that
records only a moment of standing) is searched with windows of its own length down to
``min_frames``. With no static trial at all, :func:`find_stillest_window` takes the stillest
short window of a dynamic trial, however much it moves, and reports that motion.

Video keypoints jitter by 10–20 mm from frame to frame even when the subject stands still,
which alone exceeds every threshold; so the root-relative trajectories are first low-passed
at ``smoothing_cutoff_hz`` (zero-phase Butterworth), and what is measured is postural drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pipeline.errors import ScalingError, StaticTrialError
from pipeline.filtering.butterworth import filter_trajectories
from pipeline.markers import ROOT, ROOT_PAIR
from pipeline.stage_configs import FilterConfig, StaticWindowConfig
from pipeline.trajectories import MarkerTrajectories

#: Fallback roots, tried in order when ``midHip`` is absent: hip keypoints, then pelvis markers.
PELVIS_MARKERS: tuple[tuple[str, ...], ...] = (
    ROOT_PAIR,
    ("r.ASIS_study", "L.ASIS_study", "r.PSIS_study", "L.PSIS_study"),
)


@dataclass(frozen=True)
class StaticWindow:
    """A still window: frames ``[start, stop)``, times ``[start_s, end_s]`` (inclusive)."""

    start: int
    stop: int
    start_s: float
    end_s: float
    threshold_mm: float
    motion_mm: float
    root: str

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def root_trajectory(traj: MarkerTrajectories) -> tuple[np.ndarray | None, str]:
    """``(T, 3)`` root position and its description: midHip, else the mean of hips or of the
    pelvis markers; ``(None, "none")`` when none of them is present."""
    if ROOT in traj.names:
        return traj.marker(ROOT), ROOT
    for group in PELVIS_MARKERS:
        if all(n in traj.names for n in group):
            return traj.select(group).positions.mean(axis=1), "mean of " + "/".join(group)
    return None, "none"


def find_static_window(
    traj: MarkerTrajectories, config: StaticWindowConfig | None = None
) -> StaticWindow:
    """The stillest window of ``traj`` (positions ``(T, M, 3)`` in metres), relaxing the
    threshold until one is found; raises StaticTrialError if none meets the loosest one."""
    cfg = config or StaticWindowConfig()
    if not 0 < cfg.min_window_s <= cfg.window_s:
        raise ValueError(f"need 0 < min_window_s <= window_s, got {cfg}")
    rel, root_name = _relative(traj, cfg)
    if rel.shape[1] == 0:
        raise StaticTrialError("the static trial has no visible markers; check the TRC")
    lengths = _window_lengths(traj.rate_hz, traj.n_frames, cfg)
    if not lengths:  # a short trial: its stillest few frames will do
        lengths = list(range(traj.n_frames, cfg.min_frames - 1, -1))
    if not lengths:
        raise StaticTrialError(
            f"the static trial has {traj.n_frames} frames ({traj.n_frames / traj.rate_hz:.2f} "
            f"s), shorter than the {cfg.min_frames} frames scaling needs; record at least 2 s "
            "standing still"
        )
    motion = {n: _window_motion_mm(rel, n, cfg.min_marker_fraction) for n in lengths}
    threshold = cfg.start_threshold_mm
    while threshold <= cfg.max_threshold_mm + 1e-9:
        for n in lengths:
            m = motion[n]
            if np.nanmin(m, initial=np.inf) < threshold:
                start = int(np.nanargmin(m))
                return StaticWindow(
                    start=start,
                    stop=start + n,
                    start_s=float(traj.times[start]),
                    end_s=float(traj.times[start + n - 1]),
                    threshold_mm=float(threshold),
                    motion_mm=float(m[start]),
                    root=root_name,
                )
        threshold += cfg.threshold_step_mm
    best = min((float(np.nanmin(m, initial=np.inf)) for m in motion.values()), default=np.inf)
    shortest = min(cfg.min_window_s, min(lengths) / traj.rate_hz)
    raise StaticTrialError(
        f"no window of at least {shortest:.1f} s where markers move less than "
        f"{cfg.max_threshold_mm:.0f} mm relative to the pelvis (stillest: {best:.0f} mm); "
        f"ask the subject to stand still for 2 s at the start"
    )


def _relative(traj: MarkerTrajectories, cfg: StaticWindowConfig) -> tuple[np.ndarray, str]:
    """``(T, M', 3)`` visible markers relative to the root (low-passed), and the root's name."""
    root, root_name = root_trajectory(traj)
    rel = traj.positions if root is None else traj.positions - root[:, None, :]
    if cfg.smoothing_cutoff_hz is not None:
        smooth = FilterConfig(cutoff_hz=cfg.smoothing_cutoff_hz, max_gap_s=0.0)
        rel = filter_trajectories(rel, traj.rate_hz, smooth).positions
    keep = [i for i, n in enumerate(traj.names) if n != ROOT and np.isfinite(rel[:, i]).any()]
    return rel[:, keep], root_name


def _window_lengths(rate_hz: float, n_frames: int, cfg: StaticWindowConfig) -> list[int]:
    """Window lengths in frames, longest first, that fit in the trial."""
    out: list[int] = []
    duration = cfg.window_s
    while duration >= cfg.min_window_s - 1e-9:
        n = int(round(duration * rate_hz)) + 1
        if n <= n_frames and n not in out:
            out.append(n)
        duration -= cfg.window_step_s
    return out


def _window_motion_mm(rel: np.ndarray, n: int, min_fraction: float) -> np.ndarray:
    """``(T - n + 1,)`` worst marker motion (bounding-box diagonal, mm) of each window of
    ``n`` frames; NaN where too few markers are visible throughout the window."""
    flat = rel.reshape(rel.shape[0], -1)  # (T, 3M)
    windows = sliding_window_view(flat, n, axis=0)  # (W, 3M, n), a view
    ranges = windows.max(axis=-1) - windows.min(axis=-1)  # NaN if any sample is NaN
    diag = np.linalg.norm(ranges.reshape(ranges.shape[0], -1, 3), axis=-1) * 1e3  # (W, M)
    visible = np.isfinite(diag)
    worst = np.where(visible, diag, -np.inf).max(axis=1)
    enough = visible.sum(axis=1) >= np.ceil(min_fraction * visible.shape[1])
    return np.where(enough, worst, np.nan)


def check_units(static: MarkerTrajectories) -> None:
    """Refuse a static trial whose size says it is in the wrong units, before the window
    search turns millimetres of sway into metres (body diagonal, median over frames)."""
    finite = np.isfinite(static.positions).all(axis=2)  # (T, M)
    if finite.any(axis=0).sum() < 3:
        return
    pos = np.where(finite[..., None], static.positions, np.nan)[finite.any(axis=1)]
    extent = np.median(np.nanmax(pos, axis=1) - np.nanmin(pos, axis=1), axis=0)
    size_m = float(np.linalg.norm(extent))
    if size_m > 10.0:
        raise ScalingError(
            f"the static markers span {size_m:.0f} m: they look like millimetres read as metres; "
            "write the TRC with Units mm, or divide the positions by 1000"
        )
    if size_m < 0.05:
        raise ScalingError(
            f"the static markers span only {size_m * 1000:.1f} mm: they look like metres read as "
            "millimetres; check the TRC's Units header"
        )


def find_stillest_window(
    traj: MarkerTrajectories, window_s: float, config: StaticWindowConfig | None = None
) -> StaticWindow:
    """The window of ``window_s`` (at least ``min_frames``) that moves least relative to the
    root, however much that is: for scaling on a dynamic trial when there is no static one.
    ``threshold_mm`` is then inf. Raises StaticTrialError when no window has enough
    markers."""
    return stillest_windows(traj, window_s, 1, config)[0]


def stillest_windows(
    traj: MarkerTrajectories, window_s: float, count: int, config: StaticWindowConfig | None = None
) -> list[StaticWindow]:
    """Up to ``count`` non-overlapping windows of ``window_s``, stillest first (see
    :func:`find_stillest_window`)."""
    cfg = config or StaticWindowConfig()
    rel, root_name = _relative(traj, cfg)
    n = min(traj.n_frames, max(cfg.min_frames, int(round(window_s * traj.rate_hz)) + 1))
    m = _window_motion_mm(rel, n, cfg.min_marker_fraction) if rel.shape[1] else np.array([])
    if not np.isfinite(m).any():
        raise StaticTrialError(
            f"no {n}-frame window sees {cfg.min_marker_fraction:.0%} of the markers; "
            "the trial cannot be used for scaling"
        )
    out: list[StaticWindow] = []
    m = m.copy()
    while len(out) < count and np.isfinite(m).any():
        start = int(np.nanargmin(m))
        out.append(
            StaticWindow(
                start=start,
                stop=start + n,
                start_s=float(traj.times[start]),
                end_s=float(traj.times[start + n - 1]),
                threshold_mm=float("inf"),
                motion_mm=float(m[start]),
                root=root_name,
            )
        )
        m[max(0, start - n + 1) : start + n] = np.nan  # the next one must not overlap
    return out
