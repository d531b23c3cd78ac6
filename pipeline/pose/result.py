"""What a 2D pose stage returns, and the protocol every pose estimator follows."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pipeline.errors import InputShapeError
from pipeline.pose.layouts import Layout, to_markerflow


@dataclass(frozen=True)
class PoseResult:
    """One camera's 2D keypoints of one subject.

    ``keypoints`` is ``(T, K, 3)``: x, y in image pixels and a confidence; a keypoint that
    was not detected is ``(NaN, NaN, 0)``. ``boxes`` is the ``(T, 4)`` subject box
    (x1, y1, x2, y2) each frame was cropped to, NaN where there was none. ``source`` names
    what made the keypoints (``model@version`` or a file), for provenance.
    """

    keypoints: np.ndarray
    layout: Layout
    source: str
    fps: float | None = None
    boxes: np.ndarray | None = None

    def __post_init__(self) -> None:
        shape = self.keypoints.shape
        if self.keypoints.ndim != 3 or shape[1:] != (self.layout.n_keypoints, 3):
            raise InputShapeError(
                f"pose keypoints have shape {shape}; {self.layout.name} needs "
                f"(T, {self.layout.n_keypoints}, 3)"
            )
        if self.boxes is not None and self.boxes.shape != (shape[0], 4):
            raise InputShapeError(f"subject boxes have shape {self.boxes.shape}; need (T, 4)")

    @property
    def n_frames(self) -> int:
        return int(self.keypoints.shape[0])

    def to_markerflow(self) -> np.ndarray:
        """``(T, 20, 3)`` keypoints in :data:`pipeline.markers.KEYPOINTS` order."""
        return to_markerflow(self.keypoints, self.layout)


class PoseEstimator(Protocol):
    """Anything that turns one camera's frames into one subject's 2D keypoints."""

    def estimate(self, frames: Iterable[np.ndarray]) -> PoseResult:
        """``(H, W, 3)`` BGR uint8 frames -> :class:`PoseResult` with ``(T, K, 3)`` keypoints."""
        ...
