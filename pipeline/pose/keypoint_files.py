"""2D keypoints made elsewhere: OpenPose-style JSON folders and per-camera NPZ files.

OpenPose JSON: a folder of ``*.json``, one per frame, each with ``people[*].pose_keypoints_2d``
as a flat ``x, y, c, x, y, c, ...`` list, as OpenPose (BODY_25, BODY_25B), MMPose/RTMPose
exporters and Pose2Sim (HALPE_26, COCO-WholeBody-133) write it. Frames are ordered by the
last number in the file name, whatever the naming (``cam1_000000000012_keypoints.json``,
``Static_cam_01.00012.json``, ``cam01_000012.json``). A keypoint written as confidence 0 is
missing.

NPZ, one per camera:

- ``keypoints``: ``(T, K, 3)`` float x, y (pixels), confidence; NaN or confidence 0 where
  missing. ``(T, P, K, 3)`` holds P people per frame (NaN-padded) and goes through
  :func:`~pipeline.pose.tracking.select_subject`.
- ``layout``: str, a layout name (``coco-wholebody-133``, ``halpe-26``, ``body-25``,
  ``coco-17``).
- ``fps``: optional float, frames per second.

Where several people appear, the subject is chosen by
:func:`~pipeline.pose.tracking.select_subject`.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import KeypointFileError
from pipeline.io.atomic import atomic_path
from pipeline.pose.layouts import BODY_25, BODY_25B, Layout, get_layout, layout_for_count
from pipeline.pose.npy_members import NpyMember, npy_member, scan_triples, triples
from pipeline.pose.result import PoseResult
from pipeline.pose.tracking import TrackingConfig, select_subject

#: Frames a keypoint file may hold, NPZ or zipped JSON folder alike: 100k frames is half an
#: hour at 60 fps.
MAX_FRAMES = 100_000
#: An NPZ's keypoints may inflate to this: 100k frames of four COCO-WholeBody people in
#: float32 (the worker holds a few float64 copies of it).
MAX_NPZ_BYTES = 1024 * 1024 * 1024
#: Larger coordinates are no pixel of any camera (an 8K frame is 7,680 px wide).
MAX_COORDINATE_PX = 100_000.0
_MAX_SCALAR_BYTES = 4096

_FRAME_NUMBER = re.compile(r"(\d+)(?!.*\d)")

#: BODY_25's neck and mid-hip sit at the midpoints of its shoulders and hips; BODY_25B's
#: keypoints at those indices do not. Median misfit, as a fraction of the person's size.
_BODY25_MISFIT_BELOW = 0.04
_BODY25B_MISFIT_ABOVE = 0.08


class KeypointLimitError(KeypointFileError):
    """A keypoint file is over a limit (frames, inflated bytes): too large, not malformed."""


def frame_order(names: list[str], where: str) -> list[int]:
    """Indices that put ``names`` (``*.json`` file names) in order of their last number."""
    numbered: dict[int, int] = {}
    for i, name in enumerate(names):
        found = _FRAME_NUMBER.search(name.removesuffix(".json"))
        if found is None:
            if len(names) == 1:
                return [0]
            raise KeypointFileError(
                f"{name} has no frame number in its name; the {len(names)} files of "
                f"{where} are ordered by the last number in each name"
            )
        n = int(found.group(1))
        if n in numbered:
            raise KeypointFileError(
                f"{names[numbered[n]]} and {name} in {where} both end in frame number {n}; "
                "keep one camera's files per folder"
            )
        numbered[n] = i
    return [numbered[n] for n in sorted(numbered)]


def body25_variant(people: np.ndarray, source: str) -> Layout:
    """BODY_25 or BODY_25B for 25-keypoint people ``(N, 25, 3)``, told from the points.

    In BODY_25, index 1 (neck) and 8 (mid-hip) are the midpoints of 2/5 (shoulders) and 9/12
    (hips). In BODY_25B those indices hold an eye, an elbow, a wrist and a hip.
    """
    p = np.where(people[..., 2:] > 0, people[..., :2], np.nan)
    p = p[np.isfinite(p[..., 0]).sum(axis=1) >= 5]  # enough points to measure a body
    size = np.linalg.norm(np.nanmax(p, axis=1) - np.nanmin(p, axis=1), axis=-1)
    misfit = np.stack(
        [
            np.linalg.norm(p[:, 1] - 0.5 * (p[:, 2] + p[:, 5]), axis=-1),
            np.linalg.norm(p[:, 8] - 0.5 * (p[:, 9] + p[:, 12]), axis=-1),
        ]
    ) / np.where(size > 0, size, np.nan)
    misfit = misfit[np.isfinite(misfit)]
    median = float(np.median(misfit)) if misfit.size else float("nan")
    if median < _BODY25_MISFIT_BELOW:
        return BODY_25
    if median > _BODY25B_MISFIT_ABOVE:
        return BODY_25B
    raise KeypointFileError(
        f"{source}: 25 keypoints per person fit neither BODY_25 nor BODY_25B clearly "
        f"(neck/mid-hip misfit {median:.2f} of body size); give the layout (body-25 or body-25b)"
    )


def parse_openpose_frame(text: str | bytes, where: str) -> list[list[float]]:
    """One frame's JSON -> its people's flat ``pose_keypoints_2d`` lists."""
    try:
        data = json.loads(text)
        return [list(map(float, p["pose_keypoints_2d"])) for p in data.get("people", [])]
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError, KeyError, TypeError,
            ValueError) as exc:  # fmt: skip
        raise KeypointFileError(
            f"{where} is not an OpenPose keypoint file (need people[*].pose_keypoints_2d): {exc}"
        ) from exc


def _mark_missing(people: np.ndarray) -> np.ndarray:
    """``(..., K, 3)``: confidence <= 0 or non-finite -> ``(NaN, NaN, 0)``."""
    out = np.array(people, dtype=float)
    missing = ~(out[..., 2] > 0) | ~np.isfinite(out[..., :2]).all(axis=-1)
    out[missing] = (np.nan, np.nan, 0.0)
    return out


def _pick(
    candidates: list[np.ndarray], layout: Layout, tracking: TrackingConfig | None
) -> np.ndarray:
    """Per-frame ``(N_t, K, 3)`` people -> ``(T, K, 3)`` of the subject (NaN where absent)."""
    chosen = select_subject(candidates, tracking or TrackingConfig())
    out = np.full((len(candidates), layout.n_keypoints, 3), np.nan)
    out[..., 2] = 0.0
    for t, idx in enumerate(chosen):
        if idx >= 0:
            out[t] = candidates[t][idx]
    return out


def read_openpose_json(
    directory: Path,
    layout: Layout | str | None = None,
    fps: float | None = None,
    tracking: TrackingConfig | None = None,
) -> PoseResult:
    """A folder of ``*.json`` -> the subject's :class:`PoseResult`, frames in order.

    The layout is taken from the keypoint count (75: BODY_25 or BODY_25B, told apart by
    :func:`body25_variant`; 78: HALPE_26; 399: COCO-WholeBody-133; 51: COCO-17) unless given.
    """
    directory = Path(directory)
    files = [f for f in directory.glob("*.json") if f.is_file()]
    if not files:
        raise KeypointFileError(f"no *.json keypoint files in {directory}")
    files = [files[i] for i in frame_order([f.name for f in files], str(directory))]
    try:
        frames = [parse_openpose_frame(f.read_bytes(), str(f)) for f in files]
    except OSError as exc:
        raise KeypointFileError(f"cannot read {exc.filename}: {exc.strerror}") from exc
    return openpose_frames(frames, [str(f) for f in files], str(directory), layout, fps, tracking)


def openpose_frames(
    frames: list[list[list[float]]],
    names: list[str],
    source: str,
    layout: Layout | str | None = None,
    fps: float | None = None,
    tracking: TrackingConfig | None = None,
) -> PoseResult:
    """Per-frame people (flat ``pose_keypoints_2d`` lists), in frame order -> PoseResult."""
    lengths = {len(p) for people in frames for p in people}
    if isinstance(layout, str):
        layout = get_layout(layout)
    if layout is None:
        if not lengths:
            raise KeypointFileError(
                f"nobody is detected in any file of {source}; pass the layout explicitly"
            )
        if len(lengths) > 1 or min(lengths) % 3:
            raise KeypointFileError(
                f"{source}: pose_keypoints_2d lengths {sorted(lengths)} are not one "
                "multiple of 3 (x, y, c per keypoint)"
            )
        layout = layout_for_count(lengths.pop() // 3)
        if layout is BODY_25:
            everyone = [p for people in frames for p in people]
            layout = body25_variant(np.reshape(everyone, (-1, 25, 3)), source)
    expected = 3 * layout.n_keypoints
    bad = next(
        (n for n, ps in zip(names, frames, strict=True) if any(len(p) != expected for p in ps)),
        None,
    )
    if bad is not None:
        raise KeypointFileError(
            f"{bad}: pose_keypoints_2d should hold {expected} numbers ({layout.name}); "
            "check the layout"
        )
    candidates = [
        _mark_missing(np.reshape(ps, (-1, layout.n_keypoints, 3)))
        if ps
        else np.zeros((0, layout.n_keypoints, 3))
        for ps in frames
    ]
    for name, people in zip(names, candidates, strict=True):
        _check_coordinates(people, name)
    return PoseResult(_pick(candidates, layout, tracking), layout, source, fps)


def _check_coordinates(keypoints: np.ndarray, where: str) -> None:
    """``(..., K, 3)`` with missing points marked: refuse pixel coordinates no camera gives."""
    present = keypoints[..., 2] > 0
    largest = float(np.abs(keypoints[present][:, :2]).max()) if present.any() else 0.0
    _refuse_absurd(largest, where)


def _refuse_absurd(largest_px: float, where: str) -> None:
    if largest_px > MAX_COORDINATE_PX:
        raise KeypointFileError(
            f"{where}: keypoint coordinates reach {largest_px:.3g} px, beyond "
            f"+-{MAX_COORDINATE_PX:.0f} px; keypoints must be pixels of the camera's image "
            "(x right, y down): export them again in pixels"
        )


def read_keypoints_npz(path: Path, tracking: TrackingConfig | None = None) -> PoseResult:
    """One camera's NPZ (keys in the module docstring) -> :class:`PoseResult`. Its headers
    are checked against its stored bytes and its limits first (:func:`inspect_keypoints_npz`),
    so no header can make this allocate more than :data:`MAX_NPZ_BYTES`."""
    path = Path(path)
    summary = inspect_keypoints_npz(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            kp = np.asarray(data["keypoints"], dtype=float)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise KeypointFileError(f"cannot read {path} as .npz: {exc}") from exc
    layout = summary.layout
    kp = _mark_missing(kp)
    _check_coordinates(kp, path.name)
    if kp.ndim == 4:
        present = [frame[(frame[..., 2] > 0).any(axis=-1)] for frame in kp]
        kp = _pick(present, layout, tracking)
    return PoseResult(kp, layout, str(path), summary.fps)


@dataclass(frozen=True)
class NpzSummary:
    layout: Layout
    n_frames: int
    fps: float | None
    #: Keypoints present (finite, confidence > 0); None when the values were not scanned.
    n_present: int | None = None


def _scalar(zf: zipfile.ZipFile, name: str, where: str) -> np.ndarray:
    """A one-value member (``layout``, ``fps``), loaded once its header proves it small."""
    member = npy_member(zf, name, where)
    if math.prod(member.shape) != 1 or member.data_bytes > _MAX_SCALAR_BYTES:
        raise KeypointFileError(
            f"{where}: {name} holds {member.dtype} {member.shape}; it must be one value"
        )
    with zf.open(name) as fh:
        return np.load(fh, allow_pickle=False).reshape(())


def _check_limits(member: NpyMember, where: str) -> None:
    frames = member.shape[0]
    if frames > MAX_FRAMES:
        raise KeypointLimitError(
            f"{where} holds {frames:,} frames, over the limit of {MAX_FRAMES:,} (half an hour "
            "at 60 fps); split the recording into shorter trials"
        )
    if member.data_bytes > MAX_NPZ_BYTES:
        raise KeypointLimitError(
            f"{where}: its keypoints inflate to {member.data_bytes:,} bytes, over the limit "
            f"of {MAX_NPZ_BYTES:,}; keep fewer people per frame or split the recording"
        )


def inspect_keypoints_npz(path: Path, *, scan_values: bool = False) -> NpzSummary:
    """Check an NPZ's arrays by their headers, without loading ``keypoints`` (an upload may
    be gigabytes): the names, ``layout``, ``keypoints``' shape and dtype, ``fps``, each header
    against its stored size, and the limits (:data:`MAX_FRAMES`, :data:`MAX_NPZ_BYTES`).
    ``scan_values`` also reads the keypoints in bounded chunks, refusing a file where none is
    present or coordinates are absurd. KeypointLimitError for a file over a limit."""
    path = Path(path)
    where = path.name
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = [k for k in ("keypoints", "layout") if f"{k}.npy" not in names]
            if missing:
                raise KeypointFileError(
                    f"{where} lacks {', '.join(missing)}; it needs keypoints (T, K, 3) and "
                    "layout (str)"
                )
            layout = get_layout(str(_scalar(zf, "layout.npy", where)))
            member = npy_member(zf, "keypoints.npy", where)
            shape, dtype = member.shape, member.dtype
            k = layout.n_keypoints
            if len(shape) not in (3, 4) or shape[-2:] != (k, 3) or dtype.kind not in "fiu":
                raise KeypointFileError(
                    f"{where}: keypoints are {dtype} {shape}; {layout.name} needs numbers "
                    f"(T, {k}, 3) or (T, P, {k}, 3)"
                )
            _check_limits(member, where)
            fps = float(_scalar(zf, "fps.npy", where)) if "fps.npy" in names else None
            if fps is not None and not 1.0 <= fps <= 1000.0:
                raise KeypointFileError(f"{where}: fps {fps:g} is outside 1-1000")
            scan = scan_triples(triples(zf, member, where)) if scan_values else None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, ValueError, TypeError,
            OSError, EOFError, NotImplementedError, RuntimeError) as exc:  # fmt: skip
        raise KeypointFileError(f"cannot read {where} as .npz: {exc}") from exc
    if scan is None:
        return NpzSummary(layout, shape[0], fps)
    if scan.present == 0:
        raise KeypointFileError(
            f"{where}: no keypoint is present in any of its {shape[0]} frames (every one is "
            "NaN or has confidence 0); export the detections again, or check that the subject "
            "is in this camera's view"
        )
    _refuse_absurd(scan.max_abs_px, where)
    return NpzSummary(layout, shape[0], fps, scan.present)


def require_detections(result: PoseResult, camera: str, what: str) -> PoseResult:
    """``result`` if any frame holds a keypoint; else a KeypointFileError naming ``camera``
    and ``what`` was read (its video, its keypoint file), so the run stops at the pose step
    with the cause, not in sync with an empty array."""
    kp = result.keypoints
    present = (kp[..., 2] > 0) & np.isfinite(kp[..., :2]).all(axis=-1)
    if not present.any():
        raise KeypointFileError(
            f"camera {camera}: no person is found in any of the {kp.shape[0]} frames of "
            f"{what}; check that the recording is not black or empty and that the subject is "
            "in this camera's view (or upload keypoints that hold detections)"
        )
    return result


def write_keypoints_npz(path: Path, result: PoseResult) -> None:
    """Write ``result`` as an NPZ :func:`read_keypoints_npz` reads (temporary name, then rename)."""
    path = Path(path)
    extra = {} if result.fps is None else {"fps": np.float64(result.fps)}
    with atomic_path(path, parents=False) as tmp, tmp.open("wb") as fh:
        np.savez(fh, keypoints=result.keypoints, layout=np.str_(result.layout.name), **extra)
