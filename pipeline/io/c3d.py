"""C3D export of 3D points (enhanced markers and keypoints), written with ezc3d.

The file holds what the trial's ``markers.trc`` holds, in the same world frame (Y up; declared
to viewers as ``POINT:X_SCREEN = +X``, ``POINT:Y_SCREEN = +Y``), in millimetres
(``POINT:UNITS = mm``, the unit Vicon Nexus, Visual3D, Mokka and OpenSim's C3D adapter
expect). Points are stored as floats (``POINT:SCALE = -1``): float32 keeps about 0.1 µm at
2 m from the origin. A missing sample (NaN) is written as the C3D convention for an invalid
point, residual -1, never as a point at the origin. The first frame's number is the trial's
start time times the rate, so a reader recovers the times (0 where that would pass the header's
last frame number, 65535: C3D's 16-bit frame numbers also cap a file at 65535 frames, 18 min at
60 fps; ezc3d would cut a longer trial silently, so it is refused).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import PipelineError
from pipeline.io.atomic import atomic_path
from pipeline.trajectories import MarkerTrajectories

UNITS = "mm"
_PER_M = 1000.0
#: The C3D header's frame numbers are 16-bit
MAX_FRAMES = 65535


class C3dExportError(PipelineError):
    """3D points cannot be written as a .c3d (nothing to write, or the file cannot be)."""


def c3d_points(traj: MarkerTrajectories) -> tuple[np.ndarray, np.ndarray]:
    """``(T, M, 3)`` metres -> ezc3d's ``(4, M, T)`` points in mm and ``(1, M, T)`` residuals
    (0 for a seen point, -1 for a missing one, whose coordinates are zeroed)."""
    pos = traj.positions
    missing = ~np.isfinite(pos).all(axis=2)  # (T, M)
    xyz = np.where(missing[..., None], 0.0, pos * _PER_M)
    points = np.ones((4, pos.shape[1], pos.shape[0]))
    points[:3] = np.moveaxis(xyz, (0, 1, 2), (2, 1, 0))
    residuals = np.where(missing.T, -1.0, 0.0)[None]
    return points, residuals


def write_c3d(path: Path | str, traj: MarkerTrajectories) -> Path:
    """Write ``traj`` (metres, Y up) as a .c3d in mm; atomically (temp file, then rename)."""
    import ezc3d  # a compiled extension: loaded only when a file is written

    path = Path(path)
    if traj.n_frames == 0 or not traj.names:
        raise C3dExportError(
            f"{path.name}: no points to export ({traj.n_frames} frames, {len(traj.names)} markers)"
        )
    if not np.isfinite(traj.positions).all(axis=2).any():
        raise C3dExportError(f"{path.name}: every point of every frame is missing; nothing seen")
    if traj.n_frames > MAX_FRAMES:
        raise C3dExportError(
            f"{path.name}: {traj.n_frames} frames; a C3D holds at most {MAX_FRAMES} "
            f"(cut the trial, or use the .trc)"
        )
    first = max(int(round(traj.times[0] * traj.rate_hz)), 0)
    points, residuals = c3d_points(traj)
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [traj.rate_hz]
    point["LABELS"]["value"] = list(traj.names)
    point["UNITS"]["value"] = [UNITS]
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Y"])
    c3d["header"]["points"]["first_frame"] = first if first + traj.n_frames <= MAX_FRAMES else 0
    c3d["data"]["points"] = points
    c3d["data"]["meta_points"]["residuals"] = residuals
    # C3D keeps one bit per camera (7) that saw each point; which cameras did is not tracked
    c3d["data"]["meta_points"]["camera_masks"] = np.zeros((7, *residuals.shape[1:]), dtype=bool)
    try:
        with atomic_path(path) as tmp:
            c3d.write(str(tmp))
            # ezc3d writes nothing, silently, to a path it cannot open
            if not tmp.is_file():
                raise OSError(f"ezc3d wrote no file at {tmp}")
    except OSError as exc:
        raise C3dExportError(f"cannot write {path}: {exc}") from exc
    return path
