"""The re-solves the uncertainty step runs: variants of a trial's triangulated views, each
carried through triangulation, filtering and enhancement to the markers IK takes.

Three kinds of variant, beside the ``baseline`` (all cameras, as triangulated):

- ``without:<camera>`` (3 or more cameras): that camera's views left out. The spread of these
  is the leave-one-out (jackknife) estimate of how much the answer rests on any one view.
- ``sample:<i>``: every view replaced by its reprojection plus its own residual, kept or turned
  the other way (one random sign per camera and keypoint, for the whole trial). That is a wild
  bootstrap: it keeps the size, the per-camera and per-keypoint differences and the
  frame-to-frame structure of the run's own disagreement between views, and asks how far the
  answer moves had that disagreement gone the other way. A bias held for a second, a camera a
  little off its calibration or a stretch of swapped labels moves it by about as much as it
  biased the answer; white noise, which the low-pass filter removes, hardly at all (measured
  on synthetic truth by `bench uncertainty`: this predicts a trial's error, resampling the
  residuals at other moments of the trial did not).
- ``relabel`` (a camera pair whose labels jump in time, pipeline.uncertainty.labels): the
  stretches between the jumps labelled the other way, which the pair's views cannot rule out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.camera import Camera
from pipeline.config import RunConfig
from pipeline.enhancement.enhancer import enhance
from pipeline.filtering.butterworth import filter_trajectories
from pipeline.markers import KEYPOINTS
from pipeline.trajectories import MarkerTrajectories
from pipeline.triangulation.dlt import triangulate
from pipeline.uncertainty.labels import relabelled

#: A resampled residual is scaled by sqrt(2C / (2C - 3)): a DLT point fitted to C views
#: (2C equations, 3 unknowns) leaves residuals smaller than the views' own noise.
DLT_PARAMETERS = 3


@dataclass(frozen=True)
class Variant:
    """``label``: "baseline", "without:<camera>", "sample:<i>" or "relabel"; ``views``:
    ``(C', T, K, 3)`` of the cameras ``cameras`` (indices into the trial's)."""

    label: str
    cameras: tuple[int, ...]
    views: np.ndarray


def residual_scale(n_views: np.ndarray) -> np.ndarray:
    """The factor that undoes a DLT fit's shrinking of residuals, per point seen by
    ``n_views`` views (1 where fewer than 2)."""
    n = np.asarray(n_views, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.sqrt(2 * n / (2 * n - DLT_PARAMETERS))
    return np.where(n >= 2, scale, 1.0)


@dataclass(frozen=True)
class Residuals:
    """The rig's own fit of its views: ``projected`` and ``residual`` ``(C, T, K, 2)`` px (NaN
    where a view was not used; residuals rescaled by :func:`residual_scale`), and ``used`` /
    ``seen`` ``(C, T, K)``: views the triangulation kept / views confident enough to try."""

    projected: np.ndarray
    residual: np.ndarray
    used: np.ndarray
    seen: np.ndarray

    def median_px(self) -> np.ndarray:
        """``(C,)`` each camera's median residual length over its used views."""
        length = np.linalg.norm(self.residual, axis=-1)
        return np.array([np.nanmedian(c) if np.isfinite(c).any() else np.nan for c in length])

    def used_fraction(self) -> np.ndarray:
        """``(C,)`` the fraction of each camera's confident views the triangulation kept."""
        return self.used.sum(axis=(1, 2)) / np.maximum(self.seen.sum(axis=(1, 2)), 1)


def reprojection_residuals(
    views: np.ndarray, cameras: Sequence[Camera], min_confidence: float, threshold_px: float
) -> Residuals:
    """``(C, T, K, 3)`` views -> their :class:`Residuals` from the rig's own triangulation."""
    tri = triangulate(views[..., :2], views[..., 2], cameras, min_confidence, threshold_px, True)
    C, T, K = views.shape[:3]
    flat = tri.points.reshape(-1, 3)
    projected = np.stack([cam.project(flat).reshape(T, K, 2) for cam in cameras])
    used = tri.views_used & np.isfinite(projected).all(axis=-1)
    residual = np.where(used[..., None], views[..., :2] - projected, np.nan)
    residual *= residual_scale(tri.n_views)[None, ..., None]
    seen = np.isfinite(views[..., :2]).all(axis=-1) & (views[..., 2] >= min_confidence)
    return Residuals(projected, residual, used, seen)


def _flipped(residual: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Each camera's residual of each keypoint, over the whole trial, kept or turned the other
    way (a random sign per camera and keypoint); a missing residual is 0."""
    C, _, K, _ = residual.shape
    signs = rng.choice(np.array([-1.0, 1.0]), size=(C, 1, K, 1))
    return np.nan_to_num(residual, nan=0.0) * signs


def variants(
    views: np.ndarray,
    cameras: Sequence[Camera],
    fit: Residuals,
    samples: int,
    seed: int,
    relabel: dict[int, list[tuple[int, int]]] | None = None,
) -> list[Variant]:
    """The baseline, each leave-one-camera-out (3 or more cameras), ``samples`` resampled
    variants of ``(C, T, K, 3)`` views, resampled from ``fit``, and with ``relabel`` (per
    camera index, stretches: :func:`pipeline.uncertainty.labels.pair_relabelling`) those
    stretches mirrored."""
    C = views.shape[0]
    every = tuple(range(C))
    out = [Variant("baseline", every, views)]
    if C >= 3:
        for c in every:
            keep = tuple(i for i in every if i != c)
            out.append(Variant(f"without:{cameras[c].name}", keep, views[list(keep)]))
    rng = np.random.default_rng(seed)
    for i in range(samples):
        fresh = views.copy()
        drawn = fit.projected + _flipped(fit.residual, rng)
        ok = fit.seen[..., None] & np.isfinite(drawn)
        fresh[..., :2] = np.where(ok, drawn, views[..., :2])
        out.append(Variant(f"sample:{i}", every, fresh))
    if relabel:
        out.append(Variant("relabel", every, relabelled(views, relabel)))
    return out


def variant_markers(
    variant: Variant,
    cameras: Sequence[Camera],
    fps: float,
    threshold_px: float,
    config: RunConfig,
    body: tuple[float, float],
    layout: str | None,
) -> MarkerTrajectories:
    """One variant through triangulation, filtering and enhancement: the markers and keypoints
    IK takes, as the run's own steps make them. ``body``: (height m, mass kg)."""
    cams = [cameras[i] for i in variant.cameras]
    tri_cfg = config.triangulation
    tri = triangulate(
        variant.views[..., :2],
        variant.views[..., 2],
        cams,
        tri_cfg.min_confidence,
        threshold_px,
        keep_disagreeing=True,
    )
    filtered = filter_trajectories(tri.points, fps, config.filter)
    keypoints = MarkerTrajectories.from_array(KEYPOINTS, filtered.positions, fps)
    res = enhance(keypoints, body[0], body[1], config.enhancer, layout)
    return res.markers.merged(keypoints)


def interleaved(
    per_variant: Sequence[MarkerTrajectories], frames: np.ndarray
) -> MarkerTrajectories:
    """One trajectory of ``frames`` of every variant, frame by frame (frame f of each variant,
    then the next frame): IK solves each row from the one before, so every row starts from a
    nearly identical pose, and one IK call serves every variant."""
    first = per_variant[0]
    stacked = np.stack([m.positions[frames] for m in per_variant], axis=1)  # (F, V, M, 3)
    positions = stacked.reshape(-1, *stacked.shape[2:])
    rate = first.rate_hz
    return MarkerTrajectories(first.names, positions, rate, np.arange(len(positions)) / rate)
