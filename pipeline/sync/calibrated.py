"""Time alignment of calibrated cameras: the lag whose paired frames triangulate best.

Each camera is aligned to camera 0 by the lag (frames) with the lowest median two-view
reprojection error (:mod:`pipeline.sync.lag_scan`). Unlike speed correlation this is not fooled by
periodic motion such as gait. Three methods (``SyncConfig.method``):

- ``reprojection``: every lag within ``+-max_lag_frames`` is evaluated (121 at the default).
- ``auto`` (default): lag 0 and its neighbours first, then a coarse scan (every 4th lag, on a
  subsample of frames and keypoints), then the few coarse lags that come close to the best
  are evaluated in full and the search descends to the nearest local minimum; the best rivals
  outside its lobe (its shoulders, then the best coarse lags out there, each descended) say
  how sure it is. At most :data:`MAX_LAGS_EVALUATED` lags are evaluated per camera: where a
  rival comes within ``clear_margin`` of the winner, the next rivals get what is left of
  that budget, and a camera still that close is reported ``ambiguous`` with its margin
  (there is no fallback to the full scan). Where the cameras are already in step, nothing
  beats lag 0 and about a dozen lags are evaluated. It finds the same lag as the full scan
  (tests/pipeline/sync/test_calibrated.py).
- ``none``: hardware-synced cameras; every offset is 0 and only lag 0 is evaluated.

When the error barely depends on the lag (the subject stood still), timing cannot matter:
the offset is 0 and the camera is marked ``still``. With ``auto`` or ``none``, a trial too
short to compare lags (a 12-frame static trial) takes lag 0 rather than failing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from pipeline.camera import Camera
from pipeline.errors import InputShapeError, SyncError
from pipeline.stage_configs import SyncConfig
from pipeline.sync.lag_scan import DltView, dlt_view, reprojection_curve
from pipeline.sync.velocity import HINT, SyncResult, common_spans

#: Lags this close to the best one are its own lobe, not a rival.
_LOBE_FRAMES = 2
#: ``auto`` triangulates at most this many lags per camera on the full frame sample (a full
#: scan of the default +-60 frames is 121).
MAX_LAGS_EVALUATED = 25


class _Curve:
    """The reprojection curve of one camera pair, evaluated lazily and cached; at most
    ``budget`` lags are ever evaluated (the first ones asked for win)."""

    def __init__(
        self, ref: DltView, other: DltView, config: SyncConfig, max_frames: int, budget: int
    ):
        self.ref, self.other, self.config, self.max_frames = ref, other, config, max_frames
        self.budget = budget
        self.values: dict[int, float] = {}

    def evaluate(self, lags: Sequence[int] | range) -> None:
        span = self.config.max_lag_frames
        wanted = [int(v) for v in lags if abs(v) <= span and int(v) not in self.values]
        new = sorted(dict.fromkeys(wanted[: max(self.budget - len(self.values), 0)]))
        if new:
            vals = reprojection_curve(
                self.ref, self.other, new, self.config.min_overlap_frames, self.max_frames
            )
            self.values.update(zip(new, vals.tolist(), strict=True))

    @property
    def spent(self) -> bool:
        return len(self.values) >= self.budget

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        lags = np.array(sorted(self.values))
        return lags, np.array([self.values[int(v)] for v in lags])


def _coarse(curve: _Curve) -> tuple[np.ndarray, np.ndarray]:
    """Every ``coarse_step_frames``-th lag on a subsample of frames and keypoints (not counted
    in the budget): ``(lags, px)``, inf where not comparable."""
    cfg = curve.config
    step, span = cfg.coarse_step_frames, cfg.max_lag_frames
    grid = np.unique(np.r_[-np.arange(0, span + 1, step), np.arange(0, span + 1, step)])
    K = curve.ref.uv.shape[1]
    kidx = np.unique(np.linspace(0, K - 1, min(cfg.coarse_keypoints, K)).round().astype(int))
    coarse = reprojection_curve(
        curve.ref, curve.other, grid, cfg.min_overlap_frames, cfg.coarse_frames, kidx
    )
    return grid, np.where(np.isfinite(coarse), coarse, np.inf)


def _auto_search(curve: _Curve, still_ratio: float) -> None:
    """Coarse-to-fine within the budget: lag 0, the close coarse lags in full and a descent to
    the nearest local minimum, then the best rivals outside the winner's lobe."""
    cfg = curve.config
    curve.evaluate(range(-_LOBE_FRAMES, _LOBE_FRAMES + 1))
    grid, coarse = _coarse(curve)
    order = [i for i in np.argsort(coarse, kind="stable") if np.isfinite(coarse[i])]
    half = cfg.coarse_step_frames // 2
    close = [int(grid[i]) for i in order if coarse[i] <= cfg.coarse_tolerance * coarse[order[0]]]
    for lag in close[: cfg.max_candidates]:
        curve.evaluate(range(lag - half, lag + half + 1))
    best = _descend(curve, lambda lag: True)
    if best is None:
        return
    starts = [int(grid[i]) for i in order]
    _rivals(curve, best, starts, 1)
    best = _descend(curve, lambda lag: True) or best  # a shoulder may have beaten it
    if still_ratio <= _margin(curve, best) < cfg.clear_margin:
        # Neither clearly still nor clearly observed: what is left of the budget goes to the
        # next rivals (this used to scan all 121 lags).
        _rivals(curve, best, starts)


def _rivals(curve: _Curve, best: int, coarse_order: Sequence[int], n: int | None = None) -> None:
    """The lobe's shoulders and the best ``n`` coarse lags outside the lobe of ``best``, each
    descended to a local minimum outside the lobe (all of them while the budget lasts)."""
    outside = lambda lag: abs(lag - best) > _LOBE_FRAMES  # noqa: E731
    curve.evaluate([best - _LOBE_FRAMES - 1, best + _LOBE_FRAMES + 1])
    starts = [lag for lag in coarse_order if outside(lag)]
    for lag in starts[:n]:
        if curve.spent:
            return
        curve.evaluate([lag])
        _descend(curve, outside, start=lag)


def _margin(curve: _Curve, best: int) -> float:
    """The best evaluated rival outside the lobe of ``best`` over ``best``'s error."""
    lags, vals = curve.arrays()
    rivals = vals[np.abs(lags - best) > _LOBE_FRAMES]
    return float(np.min(rivals) / max(curve.values[best], 1e-9)) if rivals.size else np.inf


def _descend(curve: _Curve, allowed: Callable[[int], bool], start: int | None = None) -> int | None:
    """From ``start`` (default: the best allowed lag evaluated), step to a local minimum of
    the full curve among the allowed lags, or until the budget is spent."""
    span = curve.config.max_lag_frames
    at = start
    while True:
        if at is None or not np.isfinite(curve.values.get(at, np.inf)):
            lags, vals = curve.arrays()
            keep = np.array([allowed(int(v)) for v in lags], dtype=bool) & np.isfinite(vals)
            if not keep.any():
                return None
            at = int(lags[keep][int(np.argmin(vals[keep]))])
        todo = [
            v for v in (at - 1, at + 1) if abs(v) <= span and allowed(v) and v not in curve.values
        ]
        if todo and not curve.spent:
            curve.evaluate(todo)
        near = [v for v in (at - 1, at, at + 1) if allowed(v) and v in curve.values]
        step = min(near, key=lambda v: curve.values[v])
        if step == at or not np.isfinite(curve.values[step]):
            return at
        at = step


def _decide(
    curve: _Curve, name: str, ref_name: str, still_ratio: float
) -> tuple[int, float, float, str]:
    """(offset, margin, reprojection px, status) from the evaluated lags of one camera."""
    cfg = curve.config
    lags, vals = curve.arrays()
    if not np.isfinite(vals).any():
        short = curve.ref.n_frames < cfg.min_overlap_frames or (
            curve.other.n_frames < cfg.min_overlap_frames
        )
        if cfg.method == "reprojection":
            raise SyncError(
                f"{name}: too few keypoints seen by both {ref_name} and {name} at any offset "
                f"within +-{cfg.max_lag_frames} frames; {HINT} (or set sync to 'none' for "
                "hardware-synced cameras)"
            )
        return 0, float("nan"), float("inf"), "short" if short else "unseen"
    best = int(np.argmin(vals))
    rivals = vals[np.abs(lags - lags[best]) > _LOBE_FRAMES]
    ratio = float(np.min(rivals) / max(vals[best], 1e-9)) if rivals.size else float("inf")
    if ratio < still_ratio:
        return 0, ratio, curve.values.get(0, float(vals[best])), "still"
    if abs(lags[best]) == cfg.max_lag_frames:
        raise SyncError(
            f"{name}: the best offset is at the edge of the +-{cfg.max_lag_frames} "
            "frame search window; raise max_lag_frames or start the recordings closer"
        )
    return int(lags[best]), ratio, float(vals[best]), "observed"


def synchronize_calibrated(
    keypoints: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    config: SyncConfig | None = None,
    max_frames: int = 150,
    still_ratio: float = 1.05,
) -> SyncResult:
    """Offsets against camera 0 of calibrated cameras, by ``config.method``.

    keypoints[c]: ``(T_c, K, 3)`` (x, y px, confidence). ``margin`` per camera is the best
    rival lag's error over the chosen one's (how sure the offset is; 1.0 for camera 0).
    """
    config = config or SyncConfig()
    if len(keypoints) != len(cameras) or len(keypoints) < 2:
        raise InputShapeError(f"need >= 2 cameras, got {len(keypoints)} and {len(cameras)}")
    for cam, kp in zip(cameras, keypoints, strict=True):
        if np.ndim(kp) != 3 or np.shape(kp)[2] != 3:
            raise InputShapeError(f"{cam.name}: keypoints must be (T, K, 3), got {np.shape(kp)}")
    views = [
        dlt_view(k, cam, config.min_confidence) for k, cam in zip(keypoints, cameras, strict=True)
    ]
    offsets, margins, errors, still = [0], [1.0], [0.0], [False]
    status, evaluated = ["reference"], [0]
    for cam, view in zip(cameras[1:], views[1:], strict=True):
        every_lag = range(-config.max_lag_frames, config.max_lag_frames + 1)
        budget = MAX_LAGS_EVALUATED if config.method == "auto" else len(every_lag)
        curve = _Curve(views[0], view, config, max_frames, budget)
        if config.method == "none":
            curve.evaluate([0])
            offset, margin, err, st = 0, float("nan"), curve.values.get(0, np.inf), "assumed"
        else:
            if config.method == "reprojection":
                curve.evaluate(every_lag)
            else:
                _auto_search(curve, still_ratio)
            offset, margin, err, st = _decide(curve, cam.name, cameras[0].name, still_ratio)
            if config.method == "auto" and st == "observed" and margin < config.clear_margin:
                st = "ambiguous"  # the best lag, but a rival comes within clear_margin
        offsets.append(offset)
        margins.append(margin)
        errors.append(float(err))
        still.append(st == "still")
        status.append(st)
        evaluated.append(len(curve.values))
    lengths = [v.n_frames for v in views]
    # An offset taken as 0 without being measured needs no minimum overlap to be trusted.
    measured = any(s in ("observed", "still") for s in status)
    spans = common_spans(offsets, lengths, config.min_overlap_frames if measured else 1)
    nan = tuple(float("nan") for _ in offsets)
    return SyncResult(
        tuple(offsets),
        nan,
        tuple(margins),
        spans,
        tuple(lengths),
        config,
        method=config.method,
        reprojection_px=tuple(errors),
        still=tuple(still),
        status=tuple(status),
        lags_evaluated=tuple(evaluated),
    )


def sync_report(names: Sequence[str], sync: SyncResult) -> dict[str, dict[str, Any]]:
    """Per camera, for report.json: the offset and how it was decided (how sure it is)."""
    return {
        n: {
            "offset_frames": o,
            "reprojection_px": e,
            "margin": m,
            "still": st,
            "status": how,
            "lags_evaluated": k,
        }
        for n, o, e, m, st, how, k in zip(
            names,
            sync.offsets_frames,
            sync.reprojection_px,
            sync.peak_margin,
            sync.still,
            sync.status,
            sync.lags_evaluated,
            strict=True,
        )
    }
