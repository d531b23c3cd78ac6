"""Pure post-processing: model outputs -> keypoints in model-input pixels.

Heatmaps (HRNet, ``(N, K, h, w)``) follow mmpose's MSRA convention: heatmap pixel ``j``
is input pixel ``j * W / w``. SimCC vectors (RTMPose, ``(N, K, W * r)`` and
``(N, K, H * r)``) put input pixel ``x`` at bin ``x * r``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from pipeline.errors import InputShapeError

Refine = Literal["dark", "quadratic", "none"]


def heatmap_argmax(heatmaps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(N, K, h, w)`` -> integer ``(N, K, 2)`` x, y of each maximum and ``(N, K)`` its value."""
    if heatmaps.ndim != 4:
        raise InputShapeError(f"heatmaps have shape {heatmaps.shape}; need (N, K, h, w)")
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n, k, h * w)
    idx = np.argmax(flat, axis=2)
    scores = np.take_along_axis(flat, idx[..., None], axis=2)[..., 0]
    locs = np.stack([idx % w, idx // w], axis=-1).astype(float)
    return locs, scores.astype(float)


def _gaussian_taps(kernel: int) -> np.ndarray:
    # cv2.getGaussianKernel's default sigma for this size, as mmpose's DARK blur uses
    sigma = 0.3 * ((kernel - 1) * 0.5 - 1) + 0.8
    taps = np.exp(-0.5 * ((np.arange(kernel) - (kernel - 1) / 2) / sigma) ** 2)
    return taps / taps.sum()


def blurred_patches(heatmaps: np.ndarray, locs: np.ndarray, kernel: int = 11) -> np.ndarray:
    """``(N, K, 5, 5)`` of the Gaussian-blurred heatmaps around each ``(N, K, 2)`` integer maximum.

    The same values as blurring the whole (zero-padded) map, as mmpose's DARK does, at a
    fraction of the cost: only the 5x5 neighbourhood the Taylor step reads is computed.
    """
    n, k, h, w = heatmaps.shape
    reach = 2 + kernel // 2
    span = np.arange(-reach, reach + 1)
    rows = locs[..., 1].astype(int)[..., None] + span  # (N, K, S)
    cols = locs[..., 0].astype(int)[..., None] + span
    nn, kk = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
    r, c = np.clip(rows, 0, h - 1)[..., :, None], np.clip(cols, 0, w - 1)[..., None, :]
    patch = heatmaps[nn[..., None, None], kk[..., None, None], r, c].astype(float)
    outside = ((rows < 0) | (rows >= h))[..., :, None] | ((cols < 0) | (cols >= w))[..., None, :]
    patch[outside] = 0.0  # zero beyond the map, as mmpose pads before blurring
    taps = _gaussian_taps(kernel)
    out = sum(t * patch[..., i : i + 5, :] for i, t in enumerate(taps))
    return sum(t * out[..., :, i : i + 5] for i, t in enumerate(taps))


def refine_dark(locs: np.ndarray, heatmaps: np.ndarray, kernel: int = 11) -> np.ndarray:
    """DARK (Zhang et al. 2020): a Newton step on the blurred log heatmap at each maximum.

    ``(N, K, 2)`` integer maxima and their ``(N, K, h, w)`` heatmaps -> refined ``(N, K, 2)``.
    Maxima within 2 px of the border, or where the log heatmap is not locally concave,
    are left as they are; the step is capped at one heatmap pixel.
    """
    h, w = heatmaps.shape[2:]
    p = np.log(np.maximum(blurred_patches(heatmaps, locs, kernel), 1e-10))
    x, y = locs[..., 0], locs[..., 1]
    inside = (x > 1) & (x < w - 2) & (y > 1) & (y < h - 2)
    c = p[..., 2, 2]
    gx, gy = 0.5 * (p[..., 2, 3] - p[..., 2, 1]), 0.5 * (p[..., 3, 2] - p[..., 1, 2])
    hxx = 0.25 * (p[..., 2, 4] - 2 * c + p[..., 2, 0])
    hyy = 0.25 * (p[..., 4, 2] - 2 * c + p[..., 0, 2])
    hxy = 0.25 * (p[..., 3, 3] - p[..., 1, 3] - p[..., 3, 1] + p[..., 1, 1])
    det = hxx * hyy - hxy**2
    concave = inside & (det > 1e-12) & (hxx < 0)
    safe = np.where(concave, det, 1.0)
    off_x = -(hyy * gx - hxy * gy) / safe
    off_y = -(hxx * gy - hxy * gx) / safe
    offset = np.clip(np.stack([off_x, off_y], axis=-1), -1.0, 1.0)
    return locs + np.where(concave[..., None], offset, 0.0)


def refine_quadratic(locs: np.ndarray, heatmaps: np.ndarray) -> np.ndarray:
    """A parabola through each maximum and its two neighbours, per axis (capped at 0.5 px).

    ``(N, K, 2)`` integer maxima and ``(N, K, h, w)`` heatmaps -> refined ``(N, K, 2)``.
    """
    n, k, h, w = heatmaps.shape
    x, y = locs[..., 0].astype(int), locs[..., 1].astype(int)
    nn, kk = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
    out = locs.copy()
    for axis, (pos, size) in enumerate(((x, w), (y, h))):
        inside = (pos > 0) & (pos < size - 1)
        p = np.clip(pos, 1, size - 2)
        if axis == 0:
            lo, mid, hi = (heatmaps[nn, kk, y, p + d] for d in (-1, 0, 1))
        else:
            lo, mid, hi = (heatmaps[nn, kk, p + d, x] for d in (-1, 0, 1))
        curv = lo - 2 * mid + hi
        ok = inside & (curv < 0)
        step = 0.5 * (lo - hi) / np.where(ok, curv, -1.0)
        out[..., axis] += np.where(ok, np.clip(step, -0.5, 0.5), 0.0)
    return out


def decode_heatmaps(
    heatmaps: np.ndarray, input_size: tuple[int, int], refine: Refine = "dark", kernel: int = 11
) -> np.ndarray:
    """``(N, K, h, w)`` heatmaps -> ``(N, K, 3)`` x, y in input pixels and the peak value."""
    locs, scores = heatmap_argmax(heatmaps)
    if refine == "dark":
        locs = refine_dark(locs, heatmaps, kernel)
    elif refine == "quadratic":
        locs = refine_quadratic(locs, heatmaps)
    h, w = heatmaps.shape[2:]
    stride = np.array([input_size[0] / w, input_size[1] / h])
    return np.concatenate([locs * stride, scores[..., None]], axis=-1)


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, split_ratio: float) -> np.ndarray:
    """``(N, K, W*r)``, ``(N, K, H*r)`` -> ``(N, K, 3)`` x, y in input pixels and a score.

    The score is the smaller of the two maxima, as in mmpose's ``get_simcc_maximum``.
    """
    if simcc_x.ndim != 3 or simcc_y.shape[:2] != simcc_x.shape[:2]:
        raise InputShapeError(
            f"SimCC outputs have shapes {simcc_x.shape} and {simcc_y.shape}; "
            "need (N, K, W*r) and (N, K, H*r)"
        )
    x = np.argmax(simcc_x, axis=2) / split_ratio
    y = np.argmax(simcc_y, axis=2) / split_ratio
    score = np.minimum(simcc_x.max(axis=2), simcc_y.max(axis=2))
    return np.stack([x, y, score], axis=-1).astype(float)


def shift_last_axis(values: np.ndarray, delta: float) -> np.ndarray:
    """``out[..., m] = values[..., m - delta]``, linearly interpolated, edges held."""
    size = values.shape[-1]
    pos = np.arange(size) - delta
    i0 = np.floor(pos).astype(int)
    frac = (pos - i0).astype(values.dtype)
    lo = np.take(values, np.clip(i0, 0, size - 1), axis=-1)
    hi = np.take(values, np.clip(i0 + 1, 0, size - 1), axis=-1)
    return lo * (1 - frac) + hi * frac


def _flip_delta(length: int, input_width: int) -> float:
    # Flipping the input maps pixel x to W-1-x; reversing an axis of L bins maps bin i to
    # L-1-i. With bin = x * L / W, the reversed axis is off by this many bins.
    return (input_width - 1) * length / input_width - (length - 1)


def flip_back_heatmaps(
    heatmaps: np.ndarray, flip_indices: np.ndarray, input_width: int
) -> np.ndarray:
    """Heatmaps of a horizontally flipped input -> ``(N, K, h, w)`` heatmaps of the original."""
    back = heatmaps[:, flip_indices, :, ::-1]
    return shift_last_axis(back, _flip_delta(heatmaps.shape[-1], input_width))


def flip_back_simcc(
    simcc_x: np.ndarray, simcc_y: np.ndarray, flip_indices: np.ndarray, input_width: int
) -> tuple[np.ndarray, np.ndarray]:
    """SimCC vectors of a horizontally flipped input -> those of the original input."""
    back_x = simcc_x[:, flip_indices, ::-1]
    back_x = shift_last_axis(back_x, _flip_delta(simcc_x.shape[-1], input_width))
    return back_x, simcc_y[:, flip_indices]
