"""One camera's OpenPose-style JSON folder, zipped (as the API takes it), read in memory.

Nothing is extracted to disk, so no member name can write outside a folder; names that
would (absolute, ``..``, drive letters, backslashes) are refused all the same, since they
mark an archive that was not made by zipping a folder. Limits on the member count and on
the declared and the actually inflated sizes stop zip bombs before they fill memory.
Directory entries, macOS ``__MACOSX/`` forks, hidden files and non-JSON members (a README)
are skipped; the JSON files must all sit in one folder.
"""

from __future__ import annotations

import contextlib
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from pipeline.errors import KeypointFileError
from pipeline.pose.keypoint_files import (
    MAX_FRAMES,
    KeypointLimitError,
    frame_order,
    openpose_frames,
    parse_openpose_frame,
)
from pipeline.pose.layouts import Layout
from pipeline.pose.result import PoseResult
from pipeline.pose.tracking import TrackingConfig


@dataclass(frozen=True)
class ZipLimits:
    #: One JSON per frame, capped as an NPZ's frames are.
    max_members: int = MAX_FRAMES
    #: A frame of a few people in COCO-WholeBody is tens of kB.
    max_member_bytes: int = 8 * 1024 * 1024
    max_total_bytes: int = 1024 * 1024 * 1024


def _unsafe(name: str) -> bool:
    path = PurePosixPath(name)
    return (
        "\\" in name
        or name.startswith("/")
        or ".." in path.parts
        or (len(name) > 1 and name[1] == ":")
        or "\x00" in name
    )


def _json_members(zf: zipfile.ZipFile, where: str, limits: ZipLimits) -> list[zipfile.ZipInfo]:
    """The archive's JSON frames in frame order, once its names and sizes pass the checks."""
    infos = zf.infolist()
    if len(infos) > limits.max_members:
        raise KeypointLimitError(
            f"{where} holds {len(infos)} files, over the limit of {limits.max_members}"
        )
    bad = next((i.filename for i in infos if _unsafe(i.filename)), None)
    if bad is not None:
        raise KeypointFileError(
            f"{where}: member {bad!r} points outside its folder; zip the camera's folder itself"
        )
    members = []
    for info in infos:
        path = PurePosixPath(info.filename)
        if info.is_dir() or "__MACOSX" in path.parts or path.name.startswith("."):
            continue
        if path.suffix.lower() == ".json":
            members.append(info)
    if not members:
        raise KeypointFileError(f"{where} holds no .json keypoint files")
    folders = sorted({str(PurePosixPath(i.filename).parent) for i in members})
    if len(folders) > 1:
        raise KeypointFileError(
            f"{where} holds JSON files in {len(folders)} folders ({', '.join(folders[:3])}); "
            "zip one camera's folder per upload"
        )
    declared = sum(i.file_size for i in members)
    big = next((i for i in members if i.file_size > limits.max_member_bytes), None)
    if big is not None or declared > limits.max_total_bytes:
        raise KeypointLimitError(
            f"{where} inflates past its limits ({limits.max_member_bytes} bytes a file, "
            f"{limits.max_total_bytes} in all)"
        )
    names = [PurePosixPath(m.filename).name for m in members]
    return [members[i] for i in frame_order(names, where)]


@contextlib.contextmanager
def _readable_zip(where: str) -> Iterator[None]:
    """An archive zipfile cannot read as a KeypointFileError that names the upload."""
    try:
        yield
    except (
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        zlib.error,
        NotImplementedError,
        EOFError,
    ) as exc:
        raise KeypointFileError(f"{where} is not a readable zip archive ({exc})") from exc
    except RuntimeError as exc:  # encrypted members
        raise KeypointFileError(f"{where}: {exc}; upload an unencrypted zip") from exc


def inspect_openpose_zip(
    path: Path | str, limits: ZipLimits = ZipLimits(), sample_frames: int = 10
) -> tuple[int, Layout]:
    """``(frames, layout)`` of a zipped JSON folder, from its member list (every check
    :func:`read_openpose_zip` makes on it) and its first ``sample_frames`` frames with
    anybody in them, without inflating the rest (an upload may be gigabytes)."""
    path = Path(path)
    where = path.name
    with _readable_zip(where), zipfile.ZipFile(path) as zf:
        members = _json_members(zf, where, limits)
        sample, sample_names = [], []
        for info in members:
            with zf.open(info) as fh:
                data = fh.read(limits.max_member_bytes + 1)
            if len(data) > limits.max_member_bytes:
                raise KeypointFileError(f"{where}: {info.filename} inflates past its limit")
            people = parse_openpose_frame(data, f"{where}:{info.filename}")
            if people:
                sample.append(people)
                sample_names.append(f"{where}:{info.filename}")
            if len(sample) >= sample_frames:
                break
    if not sample:
        raise KeypointFileError(f"{where}: nobody is detected in any of its {len(members)} frames")
    return len(members), openpose_frames(sample, sample_names, where).layout


def read_openpose_zip(
    path: Path | str,
    layout: Layout | str | None = None,
    fps: float | None = None,
    tracking: TrackingConfig | None = None,
    limits: ZipLimits = ZipLimits(),
) -> PoseResult:
    """A zip of one camera's ``*.json`` frames -> its :class:`PoseResult` (as
    :func:`~pipeline.pose.keypoint_files.read_openpose_json` reads a folder)."""
    path = Path(path)
    where = path.name
    with _readable_zip(where), zipfile.ZipFile(path) as zf:
        members = _json_members(zf, where, limits)
        frames, total = [], 0
        for info in members:
            # The declared size may lie: inflate at most one byte past the limit.
            with zf.open(info) as fh:
                data = fh.read(limits.max_member_bytes + 1)
            total += len(data)
            if len(data) > limits.max_member_bytes or total > limits.max_total_bytes:
                raise KeypointFileError(f"{where}: {info.filename} inflates past its limit")
            frames.append(parse_openpose_frame(data, f"{where}:{info.filename}"))
    names = [f"{where}:{m.filename}" for m in members]
    return openpose_frames(frames, names, str(path), layout, fps, tracking)
