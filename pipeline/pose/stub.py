"""A stand-in pose estimator for rendered videos: it finds :mod:`pipeline.synthetic.render`'s disks.

It reads pixels only, never the truth. Colours are compared in the opponent plane (each BGR
pixel minus its grey level, i.e. its component orthogonal to ``(1, 1, 1)``): blending a disk
with a neutral-grey background, by anti-aliasing or by 4:2:0 chroma blur, scales that vector
and keeps its angle. Per frame:

1. segment: pixels with chroma (max - min of B, G, R) >= ``min_chroma`` whose opponent angle
   is within ``hue_tolerance_deg`` of a palette colour's belong to that keypoint;
2. per keypoint, the largest 8-connected component of its pixels is the disk (the others are
   slivers between touching disks or compression noise); fewer than ``min_area_px`` pixels:
   not found, ``(NaN, NaN, 0)``, e.g. hidden by a nearer disk or off the image;
3. the centre is the centroid weighted by the projection of each pixel's opponent vector on
   the palette colour's (minus ``noise_chroma``), over the component grown by ``pad_px``,
   leaving out pixels segmented to another keypoint: linear in the blend, so unbiased;
4. confidence: how disk-like the disk's core (its pixels above half the peak weight: a
   blurred edge's midpoint is the true edge) is, ``isotropy * fill`` in ``[0, 1]``, with
   isotropy ``sqrt(lambda_min / lambda_max)`` of its pixel covariance and fill the area of
   its largest inscribed circle (distance transform) over its own, scaled down for cores
   under 12 px. A whole disk scores about 0.9 (0.6-0.8 for the smallest, 3 px, disks),
   half a disk under 0.45, a crescent less. Below ``min_confidence`` a keypoint is reported
   not found: such blobs are mostly slivers where two disks' colours blend into a third's,
   or disks so hidden that their centroid is off by pixels.

The result's layout is OpenPose BODY_25, which holds all 20 keypoints (``midHip`` is its
``MidHip``; the face points stay missing), so the stub's keypoints go through every reader
and writer in :mod:`pipeline.pose.keypoint_files` unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Final

import cv2
import numpy as np

from pipeline.errors import FrameError
from pipeline.markers import KEYPOINTS, ROOT
from pipeline.pose.disk_palette import PALETTE_BGR
from pipeline.pose.layouts import BODY_25
from pipeline.pose.result import PoseResult
from pipeline.video import probe_video, read_frames

STUB_VERSION: Final[str] = "stub-disks-1"
#: BODY_25 index of each of the 20 KEYPOINTS.
BODY25_INDEX: Final[tuple[int, ...]] = tuple(
    BODY_25.names.index("MidHip" if k == ROOT else k) for k in KEYPOINTS
)
#: Orthonormal basis of the plane orthogonal to grey (1, 1, 1), BGR order.
_OPPONENT: Final[np.ndarray] = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, -2.0]]) / np.array(
    [[np.sqrt(2.0)], [np.sqrt(6.0)]]
)


@dataclass(frozen=True)
class StubConfig:
    """Chroma values are in BGR levels (0-255); a palette colour's chroma is 255."""

    min_chroma: float = 40.0
    hue_tolerance_deg: float = 7.5
    noise_chroma: float = 4.0
    min_area_px: int = 6
    pad_px: int = 3
    #: Half-hidden disks (a toe behind the other toe, seen from 45°) score about 0.3: keep them.
    min_confidence: float = 0.15


def _opponent(bgr: np.ndarray) -> np.ndarray:
    """``(..., 3)`` BGR -> ``(..., 2)`` opponent-plane coordinates."""
    return np.asarray(bgr, dtype=np.float32) @ _OPPONENT.T.astype(np.float32)


_PALETTE_OPP: Final[np.ndarray] = _opponent(PALETTE_BGR.astype(np.float32))
_PALETTE_DIR: Final[np.ndarray] = _PALETTE_OPP / np.linalg.norm(_PALETTE_OPP, axis=1)[:, None]
_PALETTE_ANGLE: Final[np.ndarray] = np.arctan2(_PALETTE_OPP[:, 1], _PALETTE_OPP[:, 0])


#: Cores smaller than this (a 2 px radius disk) lose confidence in proportion.
_MIN_CORE_PX: Final[float] = 12.0
#: Opponent angle (in _ANGLE_BINS bins over [-pi, pi)) -> palette index or -1, per tolerance.
_ANGLE_BINS: Final[int] = 3600


@lru_cache(maxsize=4)
def _angle_lut(tolerance_deg: float) -> np.ndarray:
    centres = -np.pi + (np.arange(_ANGLE_BINS) + 0.5) * (2 * np.pi / _ANGLE_BINS)
    diff = np.abs(np.angle(np.exp(1j * (centres[:, None] - _PALETTE_ANGLE[None]))))
    best = np.argmin(diff, axis=1)
    lut = np.where(diff[np.arange(_ANGLE_BINS), best] <= np.deg2rad(tolerance_deg), best, -1)
    return lut.astype(np.int16)


def _coloured_pixels(frame: np.ndarray, min_chroma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(N,)`` x and y of the pixels whose chroma (max - min of B, G, R) >= ``min_chroma``."""
    b, g, r = cv2.split(frame)
    chroma = cv2.subtract(cv2.max(cv2.max(b, g), r), cv2.min(cv2.min(b, g), r))
    _, mask = cv2.threshold(chroma, min_chroma - 0.5, 255, cv2.THRESH_BINARY)
    found = cv2.findNonZero(mask)
    if found is None:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    xy = found.reshape(-1, 2).astype(np.intp)
    return xy[:, 0], xy[:, 1]


def _classify(opp: np.ndarray, tolerance_deg: float) -> np.ndarray:
    """``(N, 2)`` opponent vectors -> ``(N,)`` palette index, -1 when none is close enough."""
    angle = np.arctan2(opp[:, 1], opp[:, 0])
    bins = ((angle + np.pi) * (_ANGLE_BINS / (2 * np.pi))).astype(np.intp) % _ANGLE_BINS
    return _angle_lut(float(tolerance_deg))[bins]


def _shape_confidence(xs: np.ndarray, ys: np.ndarray) -> float:
    """``isotropy * fill`` of a component's pixels (see the module docstring)."""
    x, y = xs - xs.mean(), ys - ys.mean()
    # Each pixel is a unit square, not a point: + 1/12 on the diagonal.
    sxx, syy, sxy = (x * x).mean() + 1 / 12, (y * y).mean() + 1 / 12, (x * y).mean()
    half_gap = np.hypot(0.5 * (sxx - syy), sxy)
    lo, hi = 0.5 * (sxx + syy) - half_gap, 0.5 * (sxx + syy) + half_gap
    isotropy = np.sqrt(max(lo, 0.0) / hi)
    mask = np.zeros((int(ys.max() - ys.min()) + 3, int(xs.max() - xs.min()) + 3), np.uint8)
    mask[ys - ys.min() + 1, xs - xs.min() + 1] = 1
    inscribed = float(cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).max())
    # + 0.5: the distance transform reaches to the next pixel centre, not the edge.
    fill = min(1.0, np.pi * (inscribed + 0.5) ** 2 / xs.size)
    size = min(1.0, xs.size / _MIN_CORE_PX)  # a few noisy pixels are no disk
    return float(np.clip(isotropy * fill * size, 0.0, 1.0))


def detect_disks(frame: np.ndarray, config: StubConfig | None = None) -> np.ndarray:
    """One ``(H, W, 3)`` BGR uint8 frame -> ``(20, 3)`` x, y px and confidence per keypoint
    in KEYPOINTS order; ``(NaN, NaN, 0)`` where a disk is not found."""
    cfg = config or StubConfig()
    if not (isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3):
        raise FrameError(f"a frame must be an (H, W, 3) BGR image, got {np.shape(frame)}")
    if frame.dtype != np.uint8:
        raise FrameError(f"a frame must be uint8, got {frame.dtype}")
    out = np.full((len(KEYPOINTS), 3), np.nan)
    out[:, 2] = 0.0
    xs, ys = _coloured_pixels(frame, cfg.min_chroma)
    if xs.size == 0:
        return out
    label = _classify(_opponent(frame[ys, xs]), cfg.hue_tolerance_deg)
    owner = np.full(frame.shape[:2], -1, np.int16)  # keypoint of each strongly coloured pixel
    owner[ys, xs] = label
    for k in np.unique(label[label >= 0]):
        sel = label == k
        if np.count_nonzero(sel) < cfg.min_area_px:
            continue
        kx, ky = xs[sel], ys[sel]
        x0, y0 = int(kx.min()), int(ky.min())
        crop = np.zeros((int(ky.max()) - y0 + 1, int(kx.max()) - x0 + 1), np.uint8)
        crop[ky - y0, kx - x0] = 1
        _, comp, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[best, cv2.CC_STAT_AREA] < cfg.min_area_px:
            continue
        keep = comp[ky - y0, kx - x0] == best
        cx, cy = kx[keep], ky[keep]
        h, w = frame.shape[:2]
        if cx.min() == 0 or cy.min() == 0 or cx.max() == w - 1 or cy.max() == h - 1:
            continue  # cut by the image edge: its centroid would be biased inwards
        found = _measure(frame, owner, cx, cy, k, cfg)
        if found[2] >= cfg.min_confidence:
            out[k] = found
    return out


def _measure(
    frame: np.ndarray, owner: np.ndarray, cx: np.ndarray, cy: np.ndarray, k: int, cfg: StubConfig
) -> tuple[float, float, float]:
    """x, y and confidence of keypoint ``k``'s disk around its component's pixels ``cx, cy``."""
    h, w = frame.shape[:2]
    x0, x1 = max(int(cx.min()) - cfg.pad_px, 0), min(int(cx.max()) + cfg.pad_px + 1, w)
    y0, y1 = max(int(cy.min()) - cfg.pad_px, 0), min(int(cy.max()) + cfg.pad_px + 1, h)
    weight = _opponent(frame[y0:y1, x0:x1]) @ _PALETTE_DIR[k] - cfg.noise_chroma
    # Leave out other disks' pixels and this colour's pixels outside the component ...
    other = owner[y0:y1, x0:x1] >= 0
    other[cy - y0, cx - x0] = False
    weight[other] = 0.0
    # ... and keep to a disk around the component, so a touching neighbour's fringe stays out.
    mx, my = float(cx.mean()), float(cy.mean())
    reach = float(np.sqrt(((cx - mx) ** 2 + (cy - my) ** 2).max())) + cfg.pad_px
    gx = np.arange(x0, x1, dtype=np.float32)[None, :]
    gy = np.arange(y0, y1, dtype=np.float32)[:, None]
    weight[(gx - mx) ** 2 + (gy - my) ** 2 > reach**2] = 0.0
    np.maximum(weight, 0.0, out=weight)
    total = float(weight.sum())
    if total <= 0:
        return mx, my, 0.0
    # The shape is judged at half the peak: a blurred edge's midpoint is the disk's true edge.
    core_y, core_x = np.nonzero(weight >= 0.5 * float(weight.max()))
    return (
        float((weight * gx).sum() / total),
        float((weight * gy).sum() / total),
        _shape_confidence(core_x, core_y),
    )


class StubDetector:
    """:class:`~pipeline.pose.result.PoseEstimator` for the videos of
    :mod:`pipeline.synthetic.render`."""

    def __init__(self, config: StubConfig | None = None) -> None:
        self.config = config or StubConfig()

    def estimate(self, frames: Iterable[np.ndarray], fps: float | None = None) -> PoseResult:
        """``(H, W, 3)`` BGR uint8 frames -> BODY_25 :class:`PoseResult` ``(T, 25, 3)``."""
        detections = [detect_disks(f, self.config) for f in frames]
        if not detections:
            raise FrameError("no frames to detect keypoints in")
        ours = np.stack(detections)  # (T, 20, 3)
        kp = np.full((ours.shape[0], BODY_25.n_keypoints, 3), np.nan)
        kp[..., 2] = 0.0
        kp[:, list(BODY25_INDEX)] = ours
        return PoseResult(kp, BODY_25, STUB_VERSION, fps, _boxes(ours))

    def estimate_video(self, path: Path | str) -> PoseResult:
        """Every frame of a video file, with the file's fps."""
        info = probe_video(path)
        result = self.estimate(read_frames(path), fps=info.fps)
        return PoseResult(
            result.keypoints, BODY_25, f"{STUB_VERSION}:{path}", info.fps, result.boxes
        )


def _boxes(keypoints: np.ndarray) -> np.ndarray:
    """``(T, K, 3)`` -> ``(T, 4)`` box around the found keypoints (NaN where none)."""
    xy = keypoints[..., :2]
    found = np.isfinite(xy).all(axis=-1).any(axis=-1)
    boxes = np.full((keypoints.shape[0], 4), np.nan)
    if found.any():
        lo = np.nanmin(xy[found], axis=1)
        hi = np.nanmax(xy[found], axis=1)
        boxes[found] = np.concatenate([lo, hi], axis=1)
    return boxes
