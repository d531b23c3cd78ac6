"""Check an uploaded video with OpenCV before it is accepted, and read its timing."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2

from pipeline.pose.keypoint_files import MAX_FRAMES

FPS_RANGE = (1.0, 1000.0)


class VideoProbeError(ValueError):
    """The file is not a video the pipeline can read; `message` says what is wrong."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


@dataclass(frozen=True)
class VideoProbe:
    fps: float
    frame_count: int
    width: int
    height: int


@contextlib.contextmanager
def opened_video(path: Path) -> Iterator[cv2.VideoCapture | None]:
    """OpenCV's capture of `path` (None if it cannot be opened), released on exit."""
    capture = cv2.VideoCapture(str(path))
    try:
        yield capture if capture.isOpened() else None
    finally:
        capture.release()


def probe_video(path: Path) -> VideoProbe:
    """Open `path`, check it has a sane fps, frames and size, and decode its first frame."""
    with opened_video(path) as capture:
        if capture is None:
            raise VideoProbeError("not a readable video (corrupt, truncated or unknown format)")
        fps = float(capture.get(cv2.CAP_PROP_FPS))
        frame_count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        width = capture.get(cv2.CAP_PROP_FRAME_WIDTH)
        height = capture.get(cv2.CAP_PROP_FRAME_HEIGHT)
        low, high = FPS_RANGE
        if not (math.isfinite(fps) and low <= fps <= high):
            raise VideoProbeError(f"frame rate {fps:g} fps is outside {low:g}-{high:g}")
        if not (math.isfinite(frame_count) and frame_count >= 1):
            raise VideoProbeError("the video reports no frames")
        if frame_count > MAX_FRAMES:
            # Its 2D keypoints could not be read back (the keypoint files' limit).
            raise VideoProbeError(
                f"the video has {int(frame_count):,} frames, over the limit of {MAX_FRAMES:,}; "
                "split the recording into shorter trials"
            )
        if not (width >= 1 and height >= 1):
            raise VideoProbeError("the video reports no resolution")
        ok, frame = capture.read()
        if not ok or frame is None or frame.size == 0:
            raise VideoProbeError("the first frame cannot be decoded")
        return VideoProbe(
            fps=fps, frame_count=int(frame_count), width=int(width), height=int(height)
        )
