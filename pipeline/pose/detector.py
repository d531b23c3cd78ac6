"""Optional ONNX person detector: letterboxed frames in, per-frame person boxes out."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.errors import PoseModelError
from pipeline.pose.cards import DetectorCard
from pipeline.pose.onnx_sessions import run_batched, verified_session
from pipeline.pose.preprocessing import letterbox, normalize
from pipeline.pose.tracking import iou


def preprocess_detector(
    frames: Sequence[np.ndarray], card: DetectorCard
) -> tuple[np.ndarray, np.ndarray]:
    """``B`` ``(H, W, 3)`` BGR frames -> ``(B, 3, h, w)`` float32 input and ``(B,)`` ratios."""
    boxed = [letterbox(f, card.input_size) for f in frames]
    images = np.stack([b[0] for b in boxed])
    return normalize(images, card.mean, card.std, rgb=card.rgb), np.array([b[1] for b in boxed])


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression: ``(N, 4)``, ``(N,)`` -> indices kept, best first."""
    order = np.argsort(-scores)
    keep: list[int] = []
    while order.size:
        best, order = order[0], order[1:]
        keep.append(int(best))
        order = order[iou(boxes[best], boxes[order]) <= iou_threshold]
    return np.array(keep, dtype=np.int64)


def decode_detections(
    outputs: list[np.ndarray],
    ratios: np.ndarray,
    frame_sizes: Sequence[tuple[int, int]],
    card: DetectorCard,
) -> list[np.ndarray]:
    """Raw detector outputs -> per frame ``(N, 5)`` x1, y1, x2, y2, score in frame pixels.

    Boxes under the card's score threshold and non-person labels are dropped, overlapping
    boxes suppressed (NMS at ``card.nms_iou``), the rest clipped to the ``(w, h)`` frame.
    """
    if card.output == "dets":
        boxes, scores = outputs[0][..., :4], outputs[0][..., 4]
        labels = outputs[1] if len(outputs) > 1 else np.zeros(scores.shape)
    else:
        boxes, scores, labels = outputs[0], outputs[1], np.zeros(outputs[1].shape)
    if boxes.shape[:2] != scores.shape or labels.shape != scores.shape:
        raise PoseModelError(
            f"detector {card.name} returned boxes {boxes.shape}, scores {scores.shape}, "
            f"labels {labels.shape}; they must agree on (N, M)"
        )
    found = []
    for b, s, lab, ratio, (w, h) in zip(boxes, scores, labels, ratios, frame_sizes, strict=True):
        ok = (s >= card.score_threshold) & (lab == 0) & np.isfinite(b).all(axis=1)
        fb = b[ok].astype(float) / ratio
        fb[:, 0::2] = np.clip(fb[:, 0::2], 0, w)
        fb[:, 1::2] = np.clip(fb[:, 1::2], 0, h)
        fs = s[ok].astype(float)
        keep = nms(fb, fs, card.nms_iou)
        found.append(np.concatenate([fb[keep], fs[keep, None]], axis=1))
    return found


class PersonDetector:
    """The detector of one card; its session is loaded on first use, once per process."""

    def __init__(self, card: DetectorCard, threads: int = 1, batch_size: int = 1) -> None:
        self.card = card
        self.threads = threads
        self.batch_size = batch_size

    def detect(self, frames: Sequence[np.ndarray]) -> list[np.ndarray]:
        """``B`` BGR frames -> per frame ``(N, 5)`` person boxes with scores, in frame pixels."""
        if not frames:
            return []
        session = verified_session(self.card.model_path(), self.card.sha256, self.threads)
        x, ratios = preprocess_detector(frames, self.card)
        outputs = run_batched(session, x, self.batch_size)
        sizes = [(f.shape[1], f.shape[0]) for f in frames]
        return decode_detections(outputs, ratios, sizes, self.card)
