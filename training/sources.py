"""External motion sources: user .mot files and C3D motion capture (via pipeline.opensim.mocap)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import MotFormatError
from pipeline.io.mot import read_mot, write_mot
from pipeline.synthetic.motion_types import COORDINATES, NEUTRAL_DEG
from pipeline.trajectories import Coordinates


def read_coordinates(path: Path | str, rate_hz: float) -> Coordinates:
    """A .mot on the Pose2Sim simple model -> every COORDINATES column at ``rate_hz``.

    Missing coordinates take their neutral value; at least the pelvis, hips and knees are
    needed. Angles are unwrapped before resampling.
    """
    coords = read_mot(path)
    needed = ("pelvis_tilt", "hip_flexion_r", "hip_flexion_l", "knee_angle_r", "knee_angle_l")
    missing = [c for c in needed if c not in coords.names]
    if missing:
        raise MotFormatError(
            f"{Path(path).name} lacks {', '.join(missing)}: is it a motion of the Pose2Sim "
            "simple model (pipeline.synthetic.motion_types.COORDINATES)?"
        )
    t0, t1 = float(coords.times[0]), float(coords.times[-1])
    t = t0 + np.arange(int(np.floor((t1 - t0) * rate_hz + 1e-9)) + 1) / rate_hz
    columns = []
    for name in COORDINATES:
        if name not in coords.names:
            columns.append(np.full(t.shape, NEUTRAL_DEG.get(name, 0.0)))
            continue
        v = coords.column(name)
        if not name.endswith(("_tx", "_ty", "_tz")):
            v = np.degrees(np.unwrap(np.radians(v)))
        columns.append(np.interp(t, coords.times, v))
    return Coordinates(COORDINATES, np.stack(columns, axis=1), t - t0)


def convert_c3d(path: str, out: Path) -> tuple[str, str, float]:
    from pipeline.opensim.mocap import c3d_to_coordinates

    stem = Path(path).stem
    mot = out / "mocap" / f"{stem}.mot"
    if not mot.is_file():
        c3d_to_coordinates(path, out / "mocap" / stem, mot_path=mot)
    coords = read_mot(mot)
    return path, str(mot), float(coords.times[-1] - coords.times[0])


def write_coordinates(coords: Coordinates, path: Path | str) -> Path:
    """Save a procedural or converted motion as .mot (e.g. to look at it in OpenSim)."""
    return write_mot(path, coords, name="markerflow training motion")
