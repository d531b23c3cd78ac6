"""Pure post-processing of MediaPipe's BlazePose models (detector and landmark model).

Detector (224x224, SSD): per anchor 12 numbers, a box (cx, cy, w, h) and 4 keypoints
(x, y), all in input pixels relative to the anchor's centre, and one score logit. Keypoint
0 is the mid-hip and keypoint 1 a point above the head: they give the torso's rotation.

Landmark model (256x256 crop): 39 landmarks (33 body + 6 auxiliary) of x, y, z,
visibility, presence in crop pixels (visibility and presence are logits), a ``(39, 64, 64)``
heatmap of logits, and a pose presence flag (a probability). Auxiliary landmarks 33 and 34
are the mid-hip and the point above the head, as the detector's keypoints 0 and 1.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from pipeline.errors import InputShapeError

N_LANDMARKS: Final = 39
N_BODY: Final = 33
#: Indices of the aux landmarks (and detector keypoints) that span the torso ROI.
ROI_LANDMARKS: Final = (33, 34)
Decoding = Literal["regression", "heatmap"]

# BlazePose indices used by the small-toe rule.
_HIP = {"L": 23, "R": 24}
_ANKLE = {"L": 27, "R": 28}
_HEEL = {"L": 29, "R": 30}
_FOOT_INDEX = {"L": 31, "R": 32}
#: The small toe relative to the foot index, in foot lengths (heel to foot index) along the
#: foot, along its lateral normal and up: where OpenPose's (Body25's) small toe sits from
#: BlazePose's foot index, heel and ankle, all placed as Pose2Sim 0.10.49 places them on its
#: OpenSim model (Markers_Body25.xml's RSmallToe; Markers_BlazePose.xml's foot index, 2.9 cm
#: behind Body25's big toe: training/placements/blazepose.json). Fitted over synthetic walks
#: and squats (spread 0.002 / 0.001 / 0.005 foot lengths). Measured from Body25's big toe
#: instead, as before, the constants were (-0.172, 0.177, 0.031) and a toe derived from a
#: real foot index landed about 27 mm off.
SMALL_TOE_ALONG: Final = -0.043
SMALL_TOE_LATERAL: Final = 0.141
SMALL_TOE_UP: Final = 0.025
SMALL_TOE_RULE: Final = (
    "derived, not detected: SmallToe = FootIndex + L * (-0.043 d + 0.141 n + 0.025 u) on "
    "BlazePose's x, y, z, with L = |FootIndex - Heel|, d the unit foot axis heel -> foot "
    "index, n the unit lateral normal of the heel/foot-index/ankle plane and u = n x d "
    "(Body25's small toe on pose2sim's OpenSim foot, from BlazePose's foot index); "
    "confidence the minimum of its sources'"
)


@dataclass(frozen=True)
class SsdAnchors:
    """MediaPipe pose_detection's anchor options (SsdAnchorsCalculator)."""

    input_size: int = 224
    strides: tuple[int, ...] = (8, 16, 32, 32, 32)
    anchor_offset: float = 0.5


def ssd_anchor_centers(options: SsdAnchors = SsdAnchors()) -> np.ndarray:
    """``(A, 2)`` anchor centres in input pixels, in the model's output order (2254 for pose).

    Fixed-size anchors; consecutive layers of one stride share a grid, with two anchors
    (aspect ratio 1 and its interpolated scale) per layer at each cell.
    """
    centers = []
    layer = 0
    strides = options.strides
    while layer < len(strides):
        last = layer
        while last < len(strides) and strides[last] == strides[layer]:
            last += 1
        per_cell = 2 * (last - layer)
        cells = int(np.ceil(options.input_size / strides[layer]))
        y, x = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
        grid = np.stack([x, y], axis=-1).reshape(-1, 1, 2) + options.anchor_offset
        grid = np.repeat(grid, per_cell, axis=1).reshape(-1, 2)
        centers.append(grid * options.input_size / cells)
        layer = last
    return np.concatenate(centers)


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(np.asarray(x, dtype=float), -100.0, 100.0)))


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one ``(4,)`` x1, y1, x2, y2 box with ``(N, 4)`` boxes -> ``(N,)``."""
    lo = np.maximum(box[:2], boxes[:, :2])
    hi = np.minimum(box[2:], boxes[:, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=1)
    area = np.prod(box[2:] - box[:2])
    areas = np.prod(boxes[:, 2:] - boxes[:, :2], axis=1)
    return inter / np.maximum(area + areas - inter, 1e-12)


def weighted_nms(
    boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray, iou_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MediaPipe's weighted NMS: each kept detection is the score-weighted mean of its cluster.

    ``(N, 4)`` boxes, ``(N, P, 2)`` keypoints, ``(N,)`` scores -> the kept ones, best first.
    """
    order = np.argsort(-scores)
    out_b, out_k, out_s = [], [], []
    while order.size:
        overlap = box_iou(boxes[order[0]], boxes[order])
        cluster, order_rest = order[overlap > iou_threshold], order[overlap <= iou_threshold]
        w = scores[cluster] / scores[cluster].sum()
        out_b.append(w @ boxes[cluster])
        out_k.append(np.tensordot(w, keypoints[cluster], axes=1))
        out_s.append(scores[order[0]])
        order = order_rest
    if not out_b:
        return np.zeros((0, 4)), np.zeros((0, keypoints.shape[1], 2)), np.zeros(0)
    return np.array(out_b), np.array(out_k), np.array(out_s)


def decode_detector(
    raw_boxes: np.ndarray,
    raw_scores: np.ndarray,
    anchors: np.ndarray,
    score_threshold: float = 0.5,
    iou_threshold: float = 0.3,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(B, A, 12)`` and ``(B, A, 1)`` outputs -> per image (boxes, keypoints, scores).

    Boxes ``(N, 4)`` x1, y1, x2, y2 and keypoints ``(N, 4, 2)`` are in input pixels.
    """
    if raw_boxes.ndim != 3 or raw_boxes.shape[1:] != (anchors.shape[0], 12):
        raise InputShapeError(
            f"detector boxes have shape {raw_boxes.shape}; need (B, {anchors.shape[0]}, 12)"
        )
    found = []
    for rb, rs in zip(raw_boxes, raw_scores[..., 0], strict=True):
        scores = sigmoid(rs)
        ok = scores >= score_threshold
        centre = rb[ok, :2] + anchors[ok]
        half = 0.5 * rb[ok, 2:4]
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        kps = rb[ok, 4:].reshape(-1, 4, 2) + anchors[ok, None, :]
        found.append(weighted_nms(boxes, kps, scores[ok], iou_threshold))
    return found


def refine_with_heatmap(
    xy: np.ndarray, heatmaps: np.ndarray, input_size: int, kernel: int = 7, min_conf: float = 0.5
) -> np.ndarray:
    """MediaPipe's RefineLandmarksFromHeatmap: ``(B, K, 2)`` crop px, ``(B, K, h, w)`` logits.

    Each landmark whose ``kernel``-wide window around it holds a cell of sigmoid score at
    least ``min_conf`` moves to the window's score-weighted mean cell; the others keep their
    regressed position. Cell ``i`` is at ``i * stride`` as in MediaPipe: on real crops
    that convention agrees with the regression on average (mean offset < 0.2 crop px),
    while cell centres (``(i + 0.5) * stride``) would sit 2 px off.
    """
    b, k, h, w = heatmaps.shape
    stride = input_size / w
    half = kernel // 2
    cell = np.floor(xy / stride).astype(int)
    span = np.arange(-half, half + 1)
    rows = cell[..., 1, None] + span
    cols = cell[..., 0, None] + span
    inside_r = (rows >= 0) & (rows < h)
    inside_c = (cols >= 0) & (cols < w)
    bb, kk = np.meshgrid(np.arange(b), np.arange(k), indexing="ij")
    patch = sigmoid(
        heatmaps[
            bb[..., None, None],
            kk[..., None, None],
            np.clip(rows, 0, h - 1)[..., :, None],
            np.clip(cols, 0, w - 1)[..., None, :],
        ]
    )
    patch = patch * (inside_r[..., :, None] & inside_c[..., None, :])
    total = patch.sum(axis=(-2, -1))
    mean_r = (patch * rows[..., :, None]).sum(axis=(-2, -1)) / np.maximum(total, 1e-12)
    mean_c = (patch * cols[..., None, :]).sum(axis=(-2, -1)) / np.maximum(total, 1e-12)
    in_map = (cell >= 0).all(axis=-1) & (cell[..., 0] < w) & (cell[..., 1] < h)
    ok = in_map & (patch.max(axis=(-2, -1)) >= min_conf) & (total > 0)
    refined = np.stack([mean_c, mean_r], axis=-1) * stride
    return np.where(ok[..., None], refined, xy)


def decode_landmarks(
    raw: np.ndarray, heatmaps: np.ndarray | None, input_size: int, decoding: Decoding
) -> np.ndarray:
    """``(B, 195)`` regression output -> ``(B, 39, 4)`` x, y (crop px), z, confidence.

    The confidence is sigmoid(visibility) * sigmoid(presence): the chance that the landmark
    is both in the crop and not occluded, which triangulation can weight by.
    """
    if raw.ndim != 2 or raw.shape[1] != N_LANDMARKS * 5:
        raise InputShapeError(f"landmarks have shape {raw.shape}; need (B, {N_LANDMARKS * 5})")
    lm = raw.reshape(-1, N_LANDMARKS, 5).astype(float)
    xy = lm[..., :2]
    if decoding == "heatmap":
        if heatmaps is None:
            raise InputShapeError("heatmap decoding needs the model's heatmap output")
        xy = refine_with_heatmap(xy, heatmaps, input_size)
    conf = sigmoid(lm[..., 3]) * sigmoid(lm[..., 4])
    return np.concatenate([xy, lm[..., 2:3], conf[..., None]], axis=-1)


def small_toe(heel: np.ndarray, tip: np.ndarray, ankle: np.ndarray, side: str) -> np.ndarray:
    """``(..., 3)`` heel, foot index and ankle of the ``side`` ("R"/"L") foot -> ``(..., 3)``
    its small toe by :data:`SMALL_TOE_RULE`, in any right-handed frame (image x, y, z or a
    Y-up world in metres alike)."""
    sign = 1.0 if side == "R" else -1.0
    axis = tip - heel
    length = np.linalg.norm(axis, axis=-1, keepdims=True)
    d = axis / np.maximum(length, 1e-9)
    # d x (ankle - heel) points to the right of the foot: lateral for the right foot.
    n = np.cross(axis, ankle - heel)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    up = np.cross(n, d)
    return tip + length * (SMALL_TOE_ALONG * d + sign * SMALL_TOE_LATERAL * n + SMALL_TOE_UP * up)


def derive_small_toes(landmarks: np.ndarray) -> np.ndarray:
    """``(..., 39 or 33, 4)`` x, y, z, conf -> ``(..., 2, 3)`` x, y, conf of R and L small toe.

    See :data:`SMALL_TOE_RULE`. x, y, z must share one scale (BlazePose's z is in the same
    units as x); the rotation is any right-handed one, so image x right, y down, z away
    from the camera works as well as the model's world frame.
    """
    out = []
    for side in "RL":
        heel, tip = landmarks[..., _HEEL[side], :3], landmarks[..., _FOOT_INDEX[side], :3]
        ankle = landmarks[..., _ANKLE[side], :3]
        toe = small_toe(heel, tip, ankle, side)
        length = np.linalg.norm(tip - heel, axis=-1)
        conf = np.minimum.reduce([landmarks[..., i[side], 3] for i in (_HEEL, _FOOT_INDEX, _ANKLE)])
        degenerate = (length < 1e-6) | ~np.isfinite(toe).all(axis=-1)
        xy = np.where(degenerate[..., None], np.nan, toe[..., :2])
        out.append(np.concatenate([xy, np.where(degenerate, 0.0, conf)[..., None]], axis=-1))
    return np.stack(out, axis=-2)
