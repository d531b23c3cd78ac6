"""Reading calibrated videos: probe, frames, and phone rotation metadata."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pipeline.errors import VideoError


@dataclass(frozen=True)
class VideoInfo:
    fps: float
    frame_count: int
    width: int
    height: int
    #: Rotation from the container metadata (phones), already applied to decoded frames.
    rotation_deg: int


def probe_video(path: Path | str, camera: str = "video") -> VideoInfo:
    """Open ``path`` and decode its first frame; sizes are those of the decoded (rotated) frames."""
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"{camera}: no video file at {path}")
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            raise VideoError(f"{camera}: {path.name} is not a video OpenCV can open")
        cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 1)
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        rotation = int(cap.get(cv2.CAP_PROP_ORIENTATION_META)) % 360
        ok, frame = cap.read()
    finally:
        cap.release()
    if not ok or frame is None:
        raise VideoError(f"{camera}: {path.name} has no decodable frame (corrupt or truncated?)")
    if not 1.0 <= fps <= 1000.0:
        raise VideoError(f"{camera}: {path.name} reports {fps:g} fps; expected 1–1000")
    if count <= 0:
        raise VideoError(f"{camera}: {path.name} reports no frames")
    return VideoInfo(fps, count, int(frame.shape[1]), int(frame.shape[0]), rotation)


#: Encoders store frames in whole 16-px macroblocks and crop the padding at the right and
#: bottom edges, so a 1080-px-wide video may have been calibrated as 1088 (or the reverse).
CODEC_PADDING_PX = 16
#: ...and padding is a sliver of the frame: a bigger difference is another resolution.
CODEC_PADDING_FRACTION = 0.02


def check_matches_calibration(
    info: VideoInfo, image_size: tuple[int, int], camera: str
) -> str | None:
    """The decoded frames must have the calibrated size: a rotated phone video that was
    calibrated in the other orientation would triangulate garbage.

    Sizes that differ by codec padding only (up to ``CODEC_PADDING_PX`` and
    ``CODEC_PADDING_FRACTION`` of each dimension) are accepted: padding sits at the right and
    bottom edges, so pixel coordinates agree from the top-left corner and are used unchanged.
    Returns a note saying so, or None on a match.
    """
    size = (info.width, info.height)
    if size == tuple(image_size):
        return None
    padding = all(
        abs(a - b) <= min(CODEC_PADDING_PX, CODEC_PADDING_FRACTION * b)
        for a, b in zip(size, image_size, strict=True)
    )
    if padding:
        return (
            f"{camera}: video frames are {info.width}x{info.height} but the camera was "
            f"calibrated at {image_size[0]}x{image_size[1]}; taken as codec padding at the "
            "right/bottom edge, so pixel coordinates are used unchanged"
        )
    turned = (
        f" after applying its {info.rotation_deg}° rotation metadata" if info.rotation_deg else ""
    )
    raise VideoError(
        f"{camera}: video frames are {info.width}x{info.height}{turned}, but the camera was "
        f"calibrated at {image_size[0]}x{image_size[1]}; record and calibrate with the phone "
        "in the same orientation and resolution"
    )


def read_frames(path: Path | str) -> Iterator[np.ndarray]:
    """Decoded BGR frames, rotated as the container metadata says, lazily."""
    if not Path(path).is_file():
        raise VideoError(f"no video file at {path}")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise VideoError(f"OpenCV cannot open {path} as a video")
    cap.set(cv2.CAP_PROP_ORIENTATION_AUTO, 1)
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            yield frame
    finally:
        cap.release()
