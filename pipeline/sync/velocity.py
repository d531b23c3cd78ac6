"""Time alignment of cameras by cross-correlating how fast the subject moves in each view.

Speed signal of a camera (as in OpenCap / Pose2Sim): per frame, the sum over keypoints of
each keypoint's image speed divided by the person's bounding-box diagonal, so near and far
cameras give comparable signals. Keypoints below ``min_confidence`` or NaN are missing; the
sum is the mean over the keypoints present times ``K``.

Sign convention: camera ``c``'s frame ``i`` shows the same instant as camera 0's frame
``i - offsets_frames[c]``; a positive offset means camera ``c`` started recording that many
frames before camera 0. The offset maximizes the Pearson correlation of the two speed
signals over the frames where both exist, within ``+-max_lag_frames``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate, correlation_lags, find_peaks

from pipeline.errors import InputShapeError, SyncError
from pipeline.stage_configs import SyncConfig

HINT = "ask the subject to raise a hand quickly at the start of the recording"


@dataclass(frozen=True)
class SyncResult:
    """Per camera (camera 0 first): offset, correlation peak and its margin over the next
    peak (1.0 for camera 0), and the common span ``(start, stop)`` in its own frames."""

    offsets_frames: tuple[int, ...]
    peak_correlation: tuple[float, ...]
    peak_margin: tuple[float, ...]
    common_span: tuple[tuple[int, int], ...]
    n_frames: tuple[int, ...]
    config: SyncConfig
    #: "speed-xcorr" (2D speed correlation), or the calibrated method that ran: "auto",
    #: "none" or "reprojection".
    method: str = "speed-xcorr"
    #: Median two-view reprojection error at the chosen offset (calibrated methods), px.
    reprojection_px: tuple[float, ...] = ()
    #: Cameras whose offset could not be observed because the subject stood still.
    still: tuple[bool, ...] = ()
    #: Per camera, how the offset was decided: "reference" (camera 0), "observed" (a clear
    #: minimum), "still" (no lag fits better: the subject stood still, offset 0), "short"
    #: (too few frames to compare lags, offset 0), "unseen" (too few keypoints seen by both
    #: views, offset 0), "assumed" (sync "none") or "ambiguous" (``auto``: the best lag found,
    #: but a rival lag within ``clear_margin`` of it; ``peak_margin`` says how close).
    status: tuple[str, ...] = ()
    #: Per camera, how many lags were triangulated on the full frame sample.
    lags_evaluated: tuple[int, ...] = ()


def speed_signal(
    points_2d: np.ndarray, confidence: np.ndarray, min_confidence: float
) -> np.ndarray:
    """``(T, K, 2)`` px + ``(T, K)`` -> ``(T,)`` normalized speed; NaN where no keypoint moved
    between two seen frames. Sample ``t`` is the motion from frame ``t - 1`` to ``t``
    (sample 0 is NaN)."""
    pts = np.where((confidence >= min_confidence)[..., None], points_2d, np.nan)
    lo, hi = np.fmin.reduce(pts, axis=1), np.fmax.reduce(pts, axis=1)  # (T, 2), NaN-skipping
    size = np.linalg.norm(hi - lo, axis=1)
    size[size <= 0] = np.nan
    step = np.linalg.norm(np.diff(pts, axis=0), axis=2) / size[1:, None]  # (T-1, K)
    K = pts.shape[1]
    counts = np.isfinite(step).sum(axis=1)
    total = np.where(np.isfinite(step), step, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(counts > 0, total / counts * K, np.nan)
    return np.concatenate([[np.nan], speed])


def _lagged_correlation(
    ref: np.ndarray, other: np.ndarray, min_overlap: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pearson correlation of ``other[j + lag]`` with ``ref[j]`` for every lag, NaN-aware.

    Returns ``(lags, r, overlap)``; ``r`` is NaN where fewer than ``min_overlap`` samples
    overlap or a signal is constant there.
    """
    mr, mo = np.isfinite(ref), np.isfinite(other)
    r0, o0 = np.where(mr, ref, 0.0), np.where(mo, other, 0.0)
    fr, fo = mr.astype(float), mo.astype(float)

    def corr(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return correlate(a, b, mode="full", method="fft")

    n = np.round(corr(fo, fr))
    s_o, s_r = corr(o0, fr), corr(fo, r0)
    s_or, s_oo, s_rr = corr(o0, r0), corr(o0**2, fr), corr(fo, r0**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        var_o, var_r = s_oo - s_o**2 / n, s_rr - s_r**2 / n
        r = (s_or - s_o * s_r / n) / np.sqrt(var_o * var_r)
    # the FFT leaves ~1e-16 relative noise: a constant stretch must not look correlated
    flat = ~(var_o > 1e-9 * np.abs(s_oo)) | ~(var_r > 1e-9 * np.abs(s_rr))
    r[(n < min_overlap) | flat] = np.nan
    return correlation_lags(len(other), len(ref), mode="full"), r, n


def synchronize(
    points_2d: Sequence[np.ndarray],
    confidences: Sequence[np.ndarray],
    config: SyncConfig | None = None,
    camera_names: Sequence[str] | None = None,
) -> SyncResult:
    """Offsets of every camera against camera 0 from per-camera 2D keypoints.

    points_2d[c]: ``(T_c, K, 2)`` px; confidences[c]: ``(T_c, K)``. Raises SyncError when a
    camera's signal is flat or its correlation peak is weak or ambiguous.
    """
    config = config or SyncConfig()
    if len(points_2d) != len(confidences) or len(points_2d) < 2:
        raise InputShapeError(
            f"need 2D points and confidences for >= 2 cameras, got "
            f"{len(points_2d)} and {len(confidences)}"
        )
    names = list(camera_names) if camera_names else [f"camera {c}" for c in range(len(points_2d))]
    signals = []
    for name, pts, conf in zip(names, points_2d, confidences, strict=True):
        pts, conf = np.asarray(pts, dtype=float), np.asarray(conf, dtype=float)
        if pts.ndim != 3 or pts.shape[2] != 2 or conf.shape != pts.shape[:2]:
            raise InputShapeError(
                f"{name}: need (T, K, 2) points and (T, K) confidences, got "
                f"{pts.shape} and {conf.shape}"
            )
        sig = speed_signal(pts, conf, config.min_confidence)
        if (
            np.isfinite(sig).sum() < config.min_overlap_frames
            or not np.nanstd(sig) > config.min_motion
        ):
            raise SyncError(
                f"{name}: the subject barely moves (or is not detected) in frames "
                f"0-{len(sig) - 1}, so the cameras cannot be synchronized; {HINT}"
            )
        signals.append(sig)

    offsets, peaks, margins = [0], [1.0], [1.0]
    for name, sig in zip(names[1:], signals[1:], strict=True):
        lags, r, _ = _lagged_correlation(signals[0], sig, config.min_overlap_frames)
        window = np.abs(lags) <= config.max_lag_frames
        lags, r = lags[window], np.where(np.isfinite(r[window]), r[window], -np.inf)
        best = int(np.argmax(r))
        if not r[best] >= config.min_peak_correlation:
            raise SyncError(
                f"{name}: its motion does not match {names[0]}'s within "
                f"+-{config.max_lag_frames} frames (best correlation {r[best]:.2f}); "
                f"check both filmed the same trial, or {HINT}"
            )
        if abs(lags[best]) == config.max_lag_frames:
            raise SyncError(
                f"{name}: the best offset is at the edge of the +-"
                f"{config.max_lag_frames} frame search window; raise max_lag_frames "
                "or start the recordings closer together"
            )
        # Local peaks other than the best; tiny bumps on the main lobe's flanks don't count.
        found = find_peaks(np.r_[-np.inf, r, -np.inf], prominence=0.01)[0] - 1
        others = [int(p) for p in found if p != best]
        rival = max(others, key=lambda p: r[p], default=None)
        second = float(r[rival]) if rival is not None else -1.0
        if r[best] - second < config.min_peak_margin:
            raise SyncError(
                f"{name}: ambiguous sync, offsets {lags[best]} and {lags[rival]} "
                f"frames fit about equally ({r[best]:.2f} vs {second:.2f}); {HINT}"
            )
        offsets.append(int(lags[best]))
        peaks.append(float(r[best]))
        margins.append(float(r[best] - second))

    lengths = [len(s) for s in signals]
    spans = common_spans(offsets, lengths, config.min_overlap_frames)
    return SyncResult(tuple(offsets), tuple(peaks), tuple(margins), spans, tuple(lengths), config)


def common_spans(
    offsets: Sequence[int], lengths: Sequence[int], min_frames: int
) -> tuple[tuple[int, int], ...]:
    """Each camera's ``(start, stop)`` of the frames all cameras share at these offsets."""
    start = max(-o for o in offsets)
    stop = min(n - o for n, o in zip(lengths, offsets, strict=True))
    if stop - start < min_frames:
        raise SyncError(
            f"the cameras overlap in only {max(stop - start, 0)} frames; "
            "start all recordings before the movement and stop them after it"
        )
    return tuple((start + o, stop + o) for o in offsets)


def trim_to_common_span(arrays: Sequence[np.ndarray], result: SyncResult) -> list[np.ndarray]:
    """Cut each camera's per-frame array (frames on axis 0) to the common span: equal lengths,
    row ``i`` of every output is the same instant."""
    if len(arrays) != len(result.n_frames):
        raise InputShapeError(f"{len(arrays)} arrays for {len(result.n_frames)} synced cameras")
    out = []
    for c, (arr, n, (a, b)) in enumerate(
        zip(arrays, result.n_frames, result.common_span, strict=True)
    ):
        if arr.shape[0] != n:
            raise InputShapeError(
                f"camera {c} has {arr.shape[0]} frames but was synchronized with {n}"
            )
        out.append(arr[a:b])
    return out
