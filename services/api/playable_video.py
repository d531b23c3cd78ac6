"""Uploaded videos as a browser can play them.

Browsers decode H.264, VP8, VP9 and AV1 only. OpenCV's own MP4 writer (fourcc `mp4v`,
MPEG-4 Part 2: the synthetic sessions, many lab scripts) and phones' HEVC are not among
them, so such an upload gets a copy, made once on first request and kept beside it in the
store: H.264 (x264 `ultrafast`) in MP4 with the ffmpeg that imageio-ffmpeg ships, else VP8
WebM through OpenCV (about 10x slower). The copy has the same frames, size (odd sizes padded
by a pixel on the right or bottom) and frame rate, and frame `i` is stamped `i / fps`, as the
pipeline counts frames, so the 2D keypoints line up with it.
"""

from __future__ import annotations

import subprocess
import threading
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import cv2

from services.api.probe import opened_video
from services.storage import ArtifactStore

#: fourcc codes (as OpenCV reports them, lower-cased) browsers decode.
BROWSER_FOURCC = frozenset({"avc1", "avc3", "h264", "x264", "vp80", "vp08", "vp90", "vp09", "av01"})
MEDIA_TYPES = {
    ".mp4": "video/mp4",
    ".m4v": "video/mp4",
    ".mov": "video/quicktime",
    ".webm": "video/webm",
    ".avi": "video/x-msvideo",
}
#: Each copy's suffix and type, in order of preference.
COPIES = {".browser.mp4": "video/mp4", ".browser.webm": "video/webm"}
TRANSCODE_TIMEOUT_S = 1800

_locks: dict[str, threading.Lock] = {}
_locks_guard = threading.Lock()


class TranscodeError(Exception):
    """The upload could not be decoded or the WebM copy not written."""


@dataclass(frozen=True)
class PlayableFile:
    path: Path
    media_type: str
    transcoded: bool


def fourcc(path: Path) -> str:
    """The video's codec as OpenCV names it, lower-cased ('' if it cannot be opened)."""
    with opened_video(path) as capture:
        if capture is None:
            return ""
        code = int(capture.get(cv2.CAP_PROP_FOURCC))
    return code.to_bytes(4, "little").decode("latin-1").strip("\x00 ").lower()


def browser_playable(path: Path) -> bool:
    return fourcc(path) in BROWSER_FOURCC


def copy_keys(upload_key: str) -> tuple[str, ...]:
    """Where an upload's browser copy may live: beside it, `<uid>.browser.mp4` or `.webm`."""
    stem = str(PurePosixPath(upload_key).with_suffix(""))
    return tuple(f"{stem}{suffix}" for suffix in COPIES)


def _ffmpeg() -> str | None:
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


def _source_fps(source: Path) -> float:
    with opened_video(source) as capture:
        fps = capture.get(cv2.CAP_PROP_FPS) if capture is not None else 0.0
    if not fps > 0:
        raise TranscodeError(f"{source.name}: OpenCV cannot read its frame rate")
    return fps


def _transcode_h264(ffmpeg: str, source: Path, target: Path) -> None:
    fps = _source_fps(source)
    command = [
        ffmpeg, "-hide_banner", "-loglevel", "error", "-nostdin", "-y", "-i", str(source),
        "-map", "0:v:0", "-an",
        # frame N at N / fps, as the pipeline counts; yuv420p needs even sizes
        "-vf", f"setpts=N/({fps!r}*TB),pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-r", repr(fps), "-fps_mode", "cfr",
        "-c:v", "libx264", "-preset", "ultrafast", "-crf", "18", "-pix_fmt", "yuv420p",
        "-threads", "2", "-movflags", "+faststart", "-f", "mp4", str(target),
    ]  # fmt: skip
    try:
        done = subprocess.run(command, capture_output=True, timeout=TRANSCODE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise TranscodeError(
            f"{source.name}: transcoding took over {TRANSCODE_TIMEOUT_S} s"
        ) from None
    if done.returncode != 0:
        tail = done.stderr.decode(errors="replace").strip()[-300:]
        raise TranscodeError(f"{source.name}: ffmpeg could not transcode it: {tail}")


def _transcode_vp8(source: Path, target: Path) -> None:
    with opened_video(source) as capture:
        if capture is None:
            raise TranscodeError(f"{source.name}: OpenCV cannot open it")
        fps = capture.get(cv2.CAP_PROP_FPS) or 30.0
        width = int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        size = (width, int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"VP80"), fps, size)
        try:
            if not writer.isOpened():
                raise TranscodeError("OpenCV cannot write VP8 WebM here")
            frames = 0
            while True:
                ok, frame = capture.read()
                if not ok:
                    break
                writer.write(frame)
                frames += 1
            if frames == 0:
                raise TranscodeError(f"{source.name}: no frame decodes")
        finally:
            writer.release()


def _lock_for(key: str) -> threading.Lock:
    with _locks_guard:
        return _locks.setdefault(key, threading.Lock())


def playable_file(store: ArtifactStore, upload_key: str, filename: str) -> PlayableFile:
    """The upload itself when a browser plays it, else its copy (made on first use;
    concurrent first requests wait for one transcode)."""
    source = store.path_for(upload_key)
    if browser_playable(source):
        media_type = MEDIA_TYPES.get(PurePosixPath(filename.lower()).suffix, "video/mp4")
        return PlayableFile(source, media_type, transcoded=False)
    mp4_key, webm_key = copy_keys(upload_key)
    with _lock_for(upload_key):
        for key, media_type in zip((mp4_key, webm_key), COPIES.values(), strict=True):
            if store.exists(key):
                return PlayableFile(store.path_for(key), media_type, transcoded=True)
        ffmpeg = _ffmpeg()
        key, media_type = (mp4_key, "video/mp4") if ffmpeg else (webm_key, "video/webm")
        target = store.path_for(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        scratch = target.with_name(f".{target.name}.part{target.suffix}")
        try:
            if ffmpeg:
                _transcode_h264(ffmpeg, source, scratch)
            else:
                _transcode_vp8(source, scratch)
            store.put_file(key, scratch)
        finally:
            scratch.unlink(missing_ok=True)
    return PlayableFile(store.path_for(key), media_type, transcoded=True)
