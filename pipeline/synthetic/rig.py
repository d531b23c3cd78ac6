"""A virtual camera rig like OpenCap's: two phones in front of the subject, about 45 deg apart.

Geometry (world frame: metres, Y up, the subject faces +X, +Z on the subject's right):
camera ``c`` stands on the horizontal circle of radius 3.5-4.0 m around the capture-volume
centre (the origin), at azimuth ``+-45 deg +- 4 deg`` from +X (cam0 on the +Z side), 1.0-1.3 m
up, and looks at a point within 10 cm of the origin at the low end of pelvis height (0.8 m:
subjects' mid-hips are 0.83-0.96 m up; aiming lower keeps the feet in a 16:9 frame), with a
roll of at most 1 deg. Intrinsics: square pixels, ``fx`` 0.78-0.88 x the image width (a
phone's wide camera), the principal point within 1% of the image size from the centre, mild
radial distortion (``k1`` in ``[-0.08, 0.08]``, ``|k2| <= 0.02``) and negligible tangential
distortion (``|p| <= 2e-4``).
With more than two cameras the azimuths are spread evenly over ``[-45, +45] deg``. A walk
of about 1.5 s (2.7 m of travel through the centre) stays in both images; the ends of longer
walks leave the frame, as in a real OpenCap session.

Time offsets follow :mod:`pipeline.sync.velocity`: camera ``c``'s frame ``i`` shows the instant of
camera 0's frame ``i - offsets_frames[c]``; a positive offset means camera ``c`` started
recording that many frames before camera 0. Camera 0's offset is 0; every other camera gets
a random non-zero integer with ``2 <= |offset| <= 6``. :func:`virtual_rig` draws one set;
:func:`trial_offsets` draws each recording (trial) of a session its own, as phones started
by hand would be.

Everything is a deterministic function of the seed.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Final

import numpy as np

from pipeline.camera import Camera
from pipeline.errors import CalibrationError

RIG_VERSION: Final[str] = "rig-1"
AZIMUTH_DEG: Final[float] = 45.0
AZIMUTH_JITTER_DEG: Final[float] = 4.0
DISTANCE_RANGE_M: Final[tuple[float, float]] = (3.5, 4.0)
HEIGHT_RANGE_M: Final[tuple[float, float]] = (1.0, 1.3)
#: Cameras aim at the capture-volume centre at about a standing subject's pelvis height.
TARGET_HEIGHT_M: Final[float] = 0.8
FOCAL_RANGE: Final[tuple[float, float]] = (0.78, 0.88)  # fx / image width
OFFSET_RANGE_FRAMES: Final[tuple[int, int]] = (2, 6)
_RIG_STREAM: Final[int] = 3  # synthetic subjects and trials use streams 1 and 2
_OFFSET_STREAM: Final[int] = 5


@dataclass(frozen=True)
class RigSpec:
    """Cameras (cam0 first) and each camera's true time offset in frames (cam0: 0)."""

    cameras: tuple[Camera, ...]
    offsets_frames: tuple[int, ...]
    fps: float

    def __post_init__(self) -> None:
        if len(self.cameras) != len(self.offsets_frames):
            raise CalibrationError(
                f"{len(self.cameras)} cameras but {len(self.offsets_frames)} offsets"
            )

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def offsets_by_name(self) -> dict[str, int]:
        return dict(zip(self.names, self.offsets_frames, strict=True))


def look_at(centre_m: np.ndarray, target_m: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """World -> camera rotation ``(3, 3)`` of a camera at ``centre_m`` looking at ``target_m``
    with the world's Y up in the image (x right, y down, z forward), then rolled."""
    z = np.asarray(target_m, float) - np.asarray(centre_m, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 1.0, 0.0])
    norm = np.linalg.norm(x)
    if norm < 1e-9:
        raise CalibrationError("a rig camera cannot look straight up or down")
    x /= norm
    R = np.stack([x, np.cross(z, x), z])
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ R


def _azimuths_deg(n_cameras: int) -> np.ndarray:
    """cam0 at +45 deg (the subject's right, +Z), the last camera at -45 deg."""
    return np.linspace(AZIMUTH_DEG, -AZIMUTH_DEG, n_cameras)


def _offset(rng: np.random.Generator) -> int:
    lo, hi = OFFSET_RANGE_FRAMES
    return int(rng.integers(lo, hi + 1)) * (1 if rng.random() < 0.5 else -1)


def virtual_rig(
    seed: int,
    n_cameras: int = 2,
    resolution: tuple[int, int] = (1280, 720),
    fps: float = 60.0,
) -> RigSpec:
    """The rig of ``seed``: ``n_cameras`` cameras named ``cam0``, ``cam1``, ... (geometry,
    intrinsics and offsets as in the module docstring). ``resolution`` is ``(w, h)`` px;
    the rig's geometry does not depend on it (only the pixel scale does)."""
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise CalibrationError(f"rig seed must be a non-negative integer, got {seed!r}")
    if n_cameras < 2:
        raise CalibrationError(f"a rig needs at least 2 cameras, got {n_cameras}")
    w, h = (int(v) for v in resolution)
    if w < 16 or h < 16:
        raise CalibrationError(f"resolution must be at least 16x16 px, got {w}x{h}")
    if not fps > 0:
        raise CalibrationError(f"fps must be positive, got {fps}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _RIG_STREAM]))
    cameras, offsets = [], []
    for c, azimuth in enumerate(_azimuths_deg(n_cameras)):
        # Draw in a fixed order and from unit ranges so the resolution never changes geometry.
        u = rng.random(11)
        a = np.deg2rad(azimuth + AZIMUTH_JITTER_DEG * (2 * u[0] - 1))
        dist = DISTANCE_RANGE_M[0] + (DISTANCE_RANGE_M[1] - DISTANCE_RANGE_M[0]) * u[1]
        height = HEIGHT_RANGE_M[0] + (HEIGHT_RANGE_M[1] - HEIGHT_RANGE_M[0]) * u[2]
        centre = np.array([dist * np.cos(a), height, dist * np.sin(a)])
        target = np.array([0.1 * (2 * u[3] - 1), TARGET_HEIGHT_M, 0.1 * (2 * u[4] - 1)])
        R = look_at(centre, target, roll_rad=np.deg2rad(2 * u[5] - 1))
        fx = w * (FOCAL_RANGE[0] + (FOCAL_RANGE[1] - FOCAL_RANGE[0]) * u[6])
        cx = (w - 1) / 2 + 0.01 * w * (2 * u[7] - 1)
        cy = (h - 1) / 2 + 0.01 * h * (2 * u[8] - 1)
        K = np.array([[fx, 0.0, cx], [0.0, fx, cy], [0.0, 0.0, 1.0]])
        p = rng.uniform(-2e-4, 2e-4, 2)
        dist_coeffs = np.array([0.08 * (2 * u[9] - 1), 0.02 * (2 * u[10] - 1), p[0], p[1], 0.0])
        cameras.append(Camera(f"cam{c}", K, dist_coeffs, (w, h), R, -R @ centre))
        offsets.append(0 if c == 0 else _offset(rng))
    return RigSpec(tuple(cameras), tuple(offsets), float(fps))


def trial_offsets(seed: int, trial: str, n_cameras: int = 2) -> tuple[int, ...]:
    """The offsets (frames, cam0 first and 0) of one recording of the rig of ``seed``; fixed
    by the seed and the trial's name."""
    if n_cameras < 1:
        raise CalibrationError(f"need at least 1 camera, got {n_cameras}")
    key = [int(seed), zlib.crc32(trial.encode()), _OFFSET_STREAM]
    rng = np.random.default_rng(np.random.SeedSequence(key))
    return (0, *(_offset(rng) for _ in range(n_cameras - 1)))
