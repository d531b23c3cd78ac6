"""Videos of a synthetic subject: one coloured disk per keypoint, seen by a virtual camera.

Each of the 20 :data:`pipeline.markers.KEYPOINTS` is a filled, anti-aliased disk of its own
fully saturated colour (:data:`PALETTE_BGR`, kept in :mod:`pipeline.pose.disk_palette` beside
the detector that looks for it).
:class:`pipeline.pose.stub.StubDetector` finds the disks by these colours.

A disk is the keypoint's projection through the camera's distortion (``Camera.project``),
with radius ``fx * disk_radius_m / depth`` pixels, at least ``min_radius_px``; disks are
drawn far to near (painter's order by camera depth), so a nearer disk hides a farther one.
The background is neutral grey (B = G = R everywhere: zero chroma, so no pixel of it can
match a palette colour), optionally with a smooth low-contrast texture fixed by a seed.

Time offsets (:mod:`pipeline.synthetic.rig`, :mod:`pipeline.sync.velocity`): camera ``c``'s
frame ``i`` shows truth frame ``i - offset`` (:func:`truth_indices`). Every camera stops at the
truth's last frame; a camera with a positive offset started ``offset`` frames early and its first
``offset`` frames repeat the first pose; one with a negative offset started late and misses
the first ``-offset`` truth frames. Videos are therefore ``T + offset`` frames long.

Files are MP4 (fourcc ``mp4v``), written to a temporary name and renamed into place.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import cv2
import numpy as np

from pipeline.camera import Camera
from pipeline.errors import InputShapeError, VideoError
from pipeline.io.atomic import atomic_path
from pipeline.markers import KEYPOINTS
from pipeline.pose.disk_palette import PALETTE_BGR
from pipeline.synthetic.rig import RigSpec
from pipeline.trajectories import MarkerTrajectories

RENDERER_VERSION: Final[str] = "disks-1"
FOURCC: Final[str] = "mp4v"


@dataclass(frozen=True)
class RenderConfig:
    """How disks and background look. ``texture_amplitude`` is the texture's grey-level std
    (0: plain background), ``texture_scale_px`` its blob size."""

    #: Small enough that heel/ankle and the two toes (4–6 cm apart) rarely hide each other.
    disk_radius_m: float = 0.015
    min_radius_px: float = 3.0
    background_level: int = 96
    texture_amplitude: float = 10.0
    texture_scale_px: float = 6.0

    def __post_init__(self) -> None:
        if not (self.disk_radius_m > 0 and self.min_radius_px >= 1):
            raise InputShapeError(
                f"disk_radius_m must be > 0 and min_radius_px >= 1, got "
                f"{self.disk_radius_m} and {self.min_radius_px}"
            )
        if not 0 <= self.background_level <= 255 or self.texture_amplitude < 0:
            raise InputShapeError("background_level must be 0-255 and texture_amplitude >= 0")


@dataclass(frozen=True)
class RenderedVideo:
    path: Path
    n_frames: int
    fps: float
    size: tuple[int, int]  # (w, h) px


def truth_indices(n_truth_frames: int, offset_frames: int) -> np.ndarray:
    """``(T + offset,)`` the truth frame each of a camera's frames shows (clipped at the ends).

    Camera frame ``i`` shows truth frame ``i - offset``; frames before the truth's start
    repeat frame 0.
    """
    n_out = n_truth_frames + int(offset_frames)
    if n_truth_frames < 1 or n_out < 1:
        raise InputShapeError(
            f"an offset of {offset_frames} frames leaves no frames of a {n_truth_frames}-frame "
            "trial"
        )
    return np.clip(np.arange(n_out) - int(offset_frames), 0, n_truth_frames - 1)


def keypoint_positions(keypoints: MarkerTrajectories) -> np.ndarray:
    """``(T, 20, 3)`` metres of the 20 KEYPOINTS, in order; error naming any missing one."""
    missing = [k for k in KEYPOINTS if k not in keypoints.names]
    if missing:
        raise InputShapeError(f"trajectories lack keypoint(s) {', '.join(missing)}")
    return keypoints.select(KEYPOINTS).positions


def project_disks(
    camera: Camera, positions_m: np.ndarray, config: RenderConfig | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T, K, 3)`` world points -> centres ``(T, K, 2)`` px, radii ``(T, K)`` px and camera
    depths ``(T, K)`` m. NaN where a disk cannot be seen: a NaN point, one behind the
    camera, beyond 1.5x the field of view (where distortion folds back), or off the image."""
    cfg = config or RenderConfig()
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise InputShapeError(f"positions must be (T, K, 3), got {pos.shape}")
    T, K = pos.shape[:2]
    flat = pos.reshape(-1, 3)
    cam = flat @ camera.R.T + camera.t
    depth = cam[:, 2]
    w, h = camera.image_size
    fx, fy, cx, cy = camera.K[0, 0], camera.K[1, 1], camera.K[0, 2], camera.K[1, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        xn, yn = cam[:, 0] / depth, cam[:, 1] / depth
        ok = (depth > 0.05) & (np.abs(xn) <= 1.5 * max(cx, w - cx) / fx)
        ok &= np.abs(yn) <= 1.5 * max(cy, h - cy) / fy
    uv = np.full((flat.shape[0], 2), np.nan)
    if ok.any():
        uv[ok] = camera.project(flat[ok])
    with np.errstate(invalid="ignore", divide="ignore"):
        radius = np.maximum(0.5 * (fx + fy) * cfg.disk_radius_m / depth, cfg.min_radius_px)
        ok &= (uv[:, 0] > -radius) & (uv[:, 0] < w - 1 + radius)
        ok &= (uv[:, 1] > -radius) & (uv[:, 1] < h - 1 + radius)
    uv[~ok] = np.nan
    radius[~ok] = np.nan
    depth = np.where(ok, depth, np.nan)
    return uv.reshape(T, K, 2), radius.reshape(T, K), depth.reshape(T, K)


def background_image(
    size: tuple[int, int], seed: int = 0, config: RenderConfig | None = None
) -> np.ndarray:
    """``(h, w, 3)`` uint8 neutral-grey background (B = G = R), textured when the amplitude
    is non-zero; deterministic from ``seed``."""
    cfg = config or RenderConfig()
    w, h = size
    grey = np.full((h, w), float(cfg.background_level), np.float32)
    if cfg.texture_amplitude > 0:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 4]))
        noise = rng.standard_normal((h, w)).astype(np.float32)
        noise = cv2.GaussianBlur(noise, (0, 0), cfg.texture_scale_px)
        noise *= cfg.texture_amplitude / max(float(noise.std()), 1e-6)
        grey += noise
    return np.repeat(np.clip(np.round(grey), 0, 255).astype(np.uint8)[..., None], 3, axis=2)


_SHIFT = 4  # cv2.circle's fractional bits: centres and radii to 1/16 px


def draw_disks(
    background: np.ndarray, centres_px: np.ndarray, radii_px: np.ndarray, depths_m: np.ndarray
) -> np.ndarray:
    """One frame: ``(K, 2)`` centres, ``(K,)`` radii and depths (NaN: not drawn) on a copy of
    ``background``, far to near, in PALETTE_BGR colours (K = 20)."""
    img = background.copy()
    scale = 1 << _SHIFT
    visible = np.flatnonzero(np.isfinite(depths_m))
    for k in visible[np.argsort(-depths_m[visible], kind="stable")]:
        x, y = centres_px[k]
        cv2.circle(
            img,
            (round(x * scale), round(y * scale)),
            round(radii_px[k] * scale),
            PALETTE_BGR[k].tolist(),
            thickness=-1,
            lineType=cv2.LINE_AA,
            shift=_SHIFT,
        )
    return img


def render_frames(
    camera: Camera,
    positions_m: np.ndarray,
    offset_frames: int = 0,
    background: np.ndarray | None = None,
    config: RenderConfig | None = None,
) -> Iterator[np.ndarray]:
    """``(T, 20, 3)`` world keypoints -> the camera's ``T + offset`` BGR frames, lazily."""
    pos = np.asarray(positions_m, dtype=float)
    if pos.ndim != 3 or pos.shape[1:] != (len(KEYPOINTS), 3):
        raise InputShapeError(f"positions must be (T, {len(KEYPOINTS)}, 3), got {pos.shape}")
    index = truth_indices(pos.shape[0], offset_frames)
    w, h = camera.image_size
    bg = background_image((w, h), 0, config) if background is None else background
    if bg.shape != (h, w, 3) or bg.dtype != np.uint8:
        raise InputShapeError(f"background must be ({h}, {w}, 3) uint8, got {bg.shape}")
    uv, radius, depth = project_disks(camera, pos, config)
    for t in index:
        yield draw_disks(bg, uv[t], radius[t], depth[t])


def write_video(
    path: Path | str,
    frames: Iterator[np.ndarray],
    fps: float,
    size: tuple[int, int],
    on_frame: Callable[[], None] | None = None,
) -> RenderedVideo:
    """Encode ``(h, w, 3)`` BGR frames to an mp4v MP4 at ``path`` (temporary name, renamed)."""
    path = Path(path)
    if size[0] % 2 or size[1] % 2:
        raise VideoError(f"{path}: mp4v needs an even width and height, got {size[0]}x{size[1]}")
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), float(fps), size)
        try:
            if not writer.isOpened():
                raise VideoError(
                    f"OpenCV cannot write {FOURCC} MP4 files here ({path}); install an "
                    "opencv-python build with FFmpeg"
                )
            n = 0
            for frame in frames:
                writer.write(frame)
                n += 1
                if on_frame is not None:
                    on_frame()
        finally:
            writer.release()
    return RenderedVideo(path, n, float(fps), (int(size[0]), int(size[1])))


def render_rig(
    out_dir: Path | str,
    rig: RigSpec,
    keypoints: MarkerTrajectories,
    seed: int = 0,
    config: RenderConfig | None = None,
    on_video: Callable[[str], None] | None = None,
) -> dict[str, RenderedVideo]:
    """``out_dir/<camera>.mp4`` for every camera of ``rig``, each with its offset applied and
    its own background texture (from ``seed`` and the camera's index); ``on_video(camera)``
    is called after each file is written."""
    pos = keypoint_positions(keypoints)
    out = {}
    for c, (camera, offset) in enumerate(zip(rig.cameras, rig.offsets_frames, strict=True)):
        bg = background_image(camera.image_size, int(seed) * 101 + c, config)
        frames = render_frames(camera, pos, offset, bg, config)
        path = Path(out_dir) / f"{camera.name}.mp4"
        out[camera.name] = write_video(path, frames, keypoints.rate_hz, camera.image_size)
        if on_video is not None:
            on_video(camera.name)
    return out


def disk_overlaps(
    centres_px: np.ndarray, radii_px: np.ndarray, depths_m: np.ndarray, margin_px: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Which disks a nearer one touches or covers, from the truth (for scoring detectors).

    ``(T, K, 2)``, ``(T, K)``, ``(T, K)`` from :func:`project_disks` -> ``(T, K)`` bool
    ``touched`` (a nearer disk comes within ``margin_px`` of it) and ``covered`` (a single
    nearer disk hides it entirely). Disks not drawn (NaN) are neither.
    """
    d = np.linalg.norm(centres_px[:, :, None, :] - centres_px[:, None, :, :], axis=-1)
    nearer = depths_m[:, None, :] < depths_m[:, :, None]  # [t, k, j]: j is nearer than k
    rk, rj = radii_px[:, :, None], radii_px[:, None, :]
    with np.errstate(invalid="ignore"):
        touched = (nearer & (d < rk + rj + margin_px)).any(axis=2)
        covered = (nearer & (d + rk <= rj + 1e-6)).any(axis=2)
    return touched, covered
