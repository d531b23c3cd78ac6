"""Check an uploaded 2D-keypoint file before it is accepted: an NPZ, or a zip of one camera's
OpenPose JSON folder, with the checks the worker's reading makes, in bounded memory."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pipeline.errors import PipelineError
from pipeline.pose.keypoint_files import KeypointLimitError, inspect_keypoints_npz
from pipeline.pose.keypoint_zip import inspect_openpose_zip

KeypointFormat = Literal["npz", "zip"]


class KeypointProbeError(ValueError):
    """The file is not a keypoint upload the worker can read; `message` says what to fix.
    `too_large`: it is over a limit (frames, inflated size), not malformed (413, not 422)."""

    def __init__(self, message: str, *, too_large: bool = False) -> None:
        super().__init__(message)
        self.message = message
        self.too_large = too_large


@dataclass(frozen=True)
class KeypointProbe:
    format: KeypointFormat
    fps: float | None
    frame_count: int
    width: None = None
    height: None = None


def keypoint_format(path: Path) -> KeypointFormat:
    """By content: an NPZ is a zip of ``.npy`` arrays; anything else zipped is a JSON folder."""
    if not zipfile.is_zipfile(path):
        raise KeypointProbeError(
            "a keypoint upload is an NPZ (keypoints, layout, fps) or a zip of one camera's "
            "OpenPose JSON folder; this file is neither"
        )
    try:
        with zipfile.ZipFile(path) as zf:
            names = [n for n in zf.namelist() if not n.endswith("/")]
    except zipfile.BadZipFile as exc:
        raise KeypointProbeError(f"not a readable zip archive ({exc})") from None
    return "npz" if names and all(n.endswith(".npy") for n in names) else "zip"


def probe_keypoints(path: Path) -> KeypointProbe:
    """Check the file as the pose step will read it, without loading it whole (an upload
    may be gigabytes): an NPZ by its array headers (checked against its stored bytes and the
    frame limit) and its values in bounded chunks (some keypoint present, none absurd), a zip
    by its members and first frames. KeypointProbeError says what is wrong."""
    fmt = keypoint_format(path)
    try:
        if fmt == "npz":
            summary = inspect_keypoints_npz(path, scan_values=True)
            return KeypointProbe(fmt, summary.fps, summary.n_frames)
        frames, _ = inspect_openpose_zip(path)
    except PipelineError as exc:
        message = str(exc).replace(path.name, "the upload")
        too_large = isinstance(exc, KeypointLimitError)
        raise KeypointProbeError(message, too_large=too_large) from None
    return KeypointProbe(fmt, None, frames)
