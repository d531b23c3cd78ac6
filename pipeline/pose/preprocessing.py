"""Pure pre-processing for top-down pose and person detection (as in mmpose / rtmlib).

A subject box is padded (x1.25 like mmpose), widened or heightened to the model's aspect
ratio, and mapped onto the model input by an affine transform; keypoints decoded in crop
pixels go back to image pixels through that transform's inverse.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from pipeline.errors import FrameError, InputShapeError

#: Pixel value YOLOX/RTMDet pad letterboxed detector inputs with.
LETTERBOX_PAD = 114


def check_frame(frame: np.ndarray, index: int) -> np.ndarray:
    """``frame`` if it is an ``(H, W, 3)`` uint8 BGR image; else :class:`FrameError`."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3:
        shape = getattr(frame, "shape", type(frame).__name__)
        raise FrameError(f"frame {index} has shape {shape}; need an (H, W, 3) BGR image")
    if frame.dtype != np.uint8:
        raise FrameError(f"frame {index} is {frame.dtype}; decode video frames as uint8 BGR")
    return frame


def box_center_scale(boxes: np.ndarray, padding: float = 1.25) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 4)`` x1, y1, x2, y2 boxes -> ``(N, 2)`` centres and ``(N, 2)`` padded w, h."""
    boxes = np.asarray(boxes, dtype=float)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise InputShapeError(f"boxes have shape {boxes.shape}; need (N, 4) x1, y1, x2, y2")
    center = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    scale = (boxes[:, 2:] - boxes[:, :2]) * padding
    return center, scale


def fix_aspect_ratio(scale: np.ndarray, aspect: float) -> np.ndarray:
    """``(N, 2)`` box w, h grown (never shrunk) to width/height ratio ``aspect``."""
    w, h = scale[:, 0], scale[:, 1]
    wide = w > h * aspect
    return np.stack([np.where(wide, w, h * aspect), np.where(wide, w / aspect, h)], axis=1)


def crop_transforms(
    center: np.ndarray, scale: np.ndarray, input_size: tuple[int, int]
) -> np.ndarray:
    """``(N, 2)`` centres and ``(N, 2)`` w, h (at the input's aspect) -> ``(N, 2, 3)`` affines.

    Each maps image pixels onto the ``input_size`` (w, h) model input, the box centre on
    the input centre (mmpose's ``get_warp_matrix`` without rotation).
    """
    w_in, h_in = input_size
    s = w_in / np.maximum(scale[:, 0], 1e-6)
    mats = np.zeros((center.shape[0], 2, 3))
    mats[:, 0, 0] = s
    mats[:, 1, 1] = s
    mats[:, 0, 2] = 0.5 * w_in - s * center[:, 0]
    mats[:, 1, 2] = 0.5 * h_in - s * center[:, 1]
    return mats


def invert_affine(mats: np.ndarray) -> np.ndarray:
    """``(N, 2, 3)`` affine transforms -> their ``(N, 2, 3)`` inverses."""
    inv_a = np.linalg.inv(mats[:, :, :2])
    return np.concatenate([inv_a, -inv_a @ mats[:, :, 2:]], axis=2)


def apply_affine(mats: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N, 2, 3)`` transforms applied to ``(N, K, 2)`` points -> ``(N, K, 2)``."""
    return points @ mats[:, :, :2].transpose(0, 2, 1) + mats[:, None, :, 2]


def warp_crops(
    frames: Sequence[np.ndarray], mats: np.ndarray, input_size: tuple[int, int]
) -> np.ndarray:
    """One crop per frame: ``N`` ``(H, W, 3)`` frames, ``(N, 2, 3)`` affines -> ``(N, h, w, 3)``."""
    w_in, h_in = input_size
    out = np.empty((len(frames), h_in, w_in, 3), dtype=np.uint8)
    for i, (frame, mat) in enumerate(zip(frames, mats, strict=True)):
        out[i] = cv2.warpAffine(
            frame, mat, (w_in, h_in), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0)
        )
    return out


def normalize(
    images: np.ndarray, mean: Sequence[float], std: Sequence[float], rgb: bool = True
) -> np.ndarray:
    """``(N, h, w, 3)`` BGR uint8 -> ``(N, 3, h, w)`` float32 ``(x - mean) / std``.

    ``mean``/``std`` are in the channel order the model takes: RGB when ``rgb`` (mmpose's
    ``bgr_to_rgb=True``), else BGR.
    """
    n, h, w, _ = images.shape
    scale = 1.0 / np.asarray(std, dtype=np.float32)
    shift = -np.asarray(mean, dtype=np.float32) * scale
    out = np.empty((n, 3, h, w), dtype=np.float32)
    for c in range(3):  # one strided pass per channel: ~10x faster than astype + transpose
        np.multiply(images[..., 2 - c if rgb else c], scale[c], out=out[:, c], dtype=np.float32)
        out[:, c] += shift[c]
    return out


def letterbox(frame: np.ndarray, input_size: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Resize keeping aspect into the top-left of an ``input_size`` (w, h) canvas padded with 114.

    Returns the ``(h, w, 3)`` image and the ratio; detector boxes map back by dividing by it.
    """
    w_in, h_in = input_size
    ratio = min(w_in / frame.shape[1], h_in / frame.shape[0])
    w_r, h_r = max(1, round(frame.shape[1] * ratio)), max(1, round(frame.shape[0] * ratio))
    canvas = np.full((h_in, w_in, 3), LETTERBOX_PAD, dtype=np.uint8)
    canvas[:h_r, :w_r] = cv2.resize(frame, (w_r, h_r), interpolation=cv2.INTER_LINEAR)
    return canvas, ratio
