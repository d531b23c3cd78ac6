"""Which of several people in a camera is the subject, frame after frame.

As in OpenCap: the largest person is taken first, then followed by continuity. Each frame
the subject's box is predicted at constant velocity and the candidate that overlaps the
prediction best (IoU, less a penalty for a change of size) is kept, so a bystander who is
briefly larger, or who crosses the subject, does not take over. After ``max_lost_frames``
without a match the largest person is taken again.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputShapeError

_MAX_FLOAT = sys.float_info.max


@dataclass(frozen=True)
class TrackingConfig:
    #: A candidate must overlap the predicted subject box at least this much to continue it.
    min_iou: float = 0.1
    #: Score = IoU - size_weight * |log(area ratio)|; resists a jump to a nearer person.
    size_weight: float = 0.5
    #: Frames without a match before the largest person is taken again.
    max_lost_frames: int = 15
    #: Keypoints above this confidence span a person's box (keypoint candidates).
    min_keypoint_confidence: float = 0.1


@dataclass(frozen=True)
class TrackState:
    """The subject's last box ``(4,)``, its per-frame change ``(4,)``, frames since seen."""

    box: np.ndarray | None = None
    velocity: np.ndarray | None = None
    lost: int = 0


def box_area(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` x1, y1, x2, y2 -> ``(N,)`` areas (0 for empty or NaN boxes)."""
    wh = np.clip(boxes[:, 2:] - boxes[:, :2], 0.0, None)
    return np.nan_to_num(wh[:, 0] * wh[:, 1])


def iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one ``(4,)`` box with each of ``(N, 4)`` boxes -> ``(N,)``."""
    lo = np.maximum(box[:2], boxes[:, :2])
    hi = np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=1)
    union = box_area(box[None])[0] + box_area(boxes) - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def boxes_from_keypoints(keypoints: np.ndarray, min_confidence: float = 0.1) -> np.ndarray:
    """``(N, K, 3)`` people -> ``(N, 4)`` boxes around their confident keypoints (NaN if none)."""
    if keypoints.ndim != 3 or keypoints.shape[2] != 3:
        raise InputShapeError(f"keypoints have shape {keypoints.shape}; need (N, K, 3)")
    ok = (keypoints[..., 2] > min_confidence) & np.isfinite(keypoints[..., :2]).all(axis=-1)
    xy = np.where(ok[..., None], keypoints[..., :2], np.nan)
    boxes = np.full((keypoints.shape[0], 4), np.nan)
    seen = ok.any(axis=1)
    boxes[seen, :2] = np.nanmin(xy[seen], axis=1)
    boxes[seen, 2:] = np.nanmax(xy[seen], axis=1)
    return boxes


def candidate_boxes(candidates: np.ndarray, config: TrackingConfig) -> np.ndarray:
    """``(N, 4)`` boxes, or ``(N, K, 3)`` keypoints turned into boxes -> ``(N, 4)``."""
    arr = np.asarray(candidates, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 4))
    if arr.ndim == 2 and arr.shape[1] == 4:
        return arr
    if arr.ndim == 3 and arr.shape[2] == 3:
        return boxes_from_keypoints(arr, config.min_keypoint_confidence)
    raise InputShapeError(
        f"candidates have shape {arr.shape}; need (N, 4) boxes or (N, K, 3) keypoints"
    )


def _area(b: Sequence[float]) -> float:
    """:func:`box_area` of one box, in Python floats (a track step's boxes are few: numpy's
    per-call cost was most of subject selection's time)."""
    w, h = b[2] - b[0], b[3] - b[1]
    a = (w if not w < 0 else 0.0) * (h if not h < 0 else 0.0)  # NaN stays NaN, as np.clip
    if a != a:
        return 0.0
    return min(a, _MAX_FLOAT)  # np.nan_to_num's inf


def _iou(box: Sequence[float], area: float, other: Sequence[float], other_area: float) -> float:
    """:func:`iou` of two finite boxes with their areas."""
    w = min(box[2], other[2]) - max(box[0], other[0])
    h = min(box[3], other[3]) - max(box[1], other[1])
    inter = (w if w > 0 else 0.0) * (h if h > 0 else 0.0)
    union = area + other_area - inter
    return inter / max(union, 1e-12) if union > 0 else 0.0


def track_step(
    state: TrackState, boxes: np.ndarray, config: TrackingConfig = TrackingConfig()
) -> tuple[int, TrackState]:
    """One frame: ``(N, 4)`` candidate boxes -> the subject's index (-1: none) and next state."""
    rows = np.asarray(boxes, dtype=float).reshape(-1, 4).tolist()
    finite = [all(math.isfinite(v) for v in b) for b in rows]
    areas = [_area(b) for b in rows]
    valid = [f and a > 0 for f, a in zip(finite, areas, strict=True)]
    if state.box is None or state.lost >= config.max_lost_frames:
        if not any(valid):
            return -1, TrackState(None, None, 0)
        best = max(range(len(rows)), key=lambda i: areas[i] if valid[i] else -1.0)
        return best, TrackState(np.array(rows[best]), np.zeros(4), 0)
    steps = state.lost + 1
    velocity = state.velocity if state.velocity is not None else np.zeros(4)
    if not any(valid):
        return -1, TrackState(state.box, velocity, state.lost + 1)
    predicted = (state.box + velocity * steps).tolist()
    predicted_area = _area(predicted)
    score = [-math.inf] * len(rows)
    for i, b in enumerate(rows):
        overlap = _iou(predicted, predicted_area, b, areas[i]) if valid[i] else 0.0
        if overlap < config.min_iou:
            continue
        # An invalid box is scored as np.nan_to_num made it: zeros where it was not finite.
        area = areas[i] if finite[i] else _area([v if math.isfinite(v) else 0.0 for v in b])
        ratio = area / max(predicted_area, 1e-12)
        score[i] = overlap - config.size_weight * abs(math.log(max(ratio, 1e-12)))
    if not any(math.isfinite(v) for v in score):
        return -1, TrackState(state.box, velocity, state.lost + 1)
    best = max(range(len(rows)), key=score.__getitem__)  # the first of equals, as np.argmax
    new_velocity = 0.5 * velocity + 0.5 * (np.array(rows[best]) - state.box) / steps
    return best, TrackState(np.array(rows[best]), new_velocity, 0)


def select_subject(
    candidates: Sequence[np.ndarray], config: TrackingConfig = TrackingConfig()
) -> np.ndarray:
    """Per-frame candidates -> ``(T,)`` index of the subject in each frame, -1 where absent.

    ``candidates[t]`` is ``(N_t, 4)`` boxes (x1, y1, x2, y2) or ``(N_t, K, 3)`` keypoints
    (x, y, confidence; boxed around the confident ones); ``N_t`` may be 0.
    """
    state = TrackState()
    chosen = np.full(len(candidates), -1, dtype=np.int64)
    for t, cand in enumerate(candidates):
        chosen[t], state = track_step(state, candidate_boxes(cand, config), config)
    return chosen
