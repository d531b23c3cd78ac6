"""What a fixed pair of cameras sees of a synthetic trial, as a 2D-keypoint upload.

The pair stands 4 m from the origin at +-45 deg, 1.2 m up, aimed at pelvis height. Each
trial starts with a quick right-arm raise so the cameras can be synchronized (a still or
periodic motion alone cannot), as a real recording would. Tests and `bench service` use it
to feed the service without rendering or pose estimation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.camera import Camera
from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import BODY_25
from pipeline.pose.result import PoseResult
from pipeline.synthetic.rig import TARGET_HEIGHT_M, look_at
from pipeline.trajectories import MarkerTrajectories

CONFIDENCE = 0.9


def fixed_pair() -> list[Camera]:
    """cam0 (+Z side) and cam1, 1280x720, no distortion."""
    out = []
    for name, azimuth_deg in (("cam0", 45.0), ("cam1", -45.0)):
        a = np.deg2rad(azimuth_deg)
        centre = np.array([4.0 * np.cos(a), 1.2, 4.0 * np.sin(a)])
        R = look_at(centre, np.array([0.0, TARGET_HEIGHT_M, 0.0]))
        K = np.array([[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]])
        out.append(Camera(name, K, np.zeros(5), (1280, 720), R, -R @ centre))
    return out


def keypoints_2d(keypoints: MarkerTrajectories, camera: Camera, source: str) -> PoseResult:
    """`keypoints` (the 20 KEYPOINTS) with the sync gesture, projected into `camera`, in
    the body-25 layout (the keypoints body-25 lacks are missing)."""
    pos = keypoints.positions.copy()
    t = np.arange(keypoints.n_frames) / keypoints.rate_hz
    raise_m = 0.35 * np.exp(-(((t - 0.3) / 0.08) ** 2))  # the sync gesture
    pos[:, KEYPOINTS.index("RWrist"), 1] += raise_m
    pos[:, KEYPOINTS.index("RElbow"), 1] += 0.5 * raise_m
    n = keypoints.n_frames
    uv = camera.project(pos.reshape(-1, 3)).reshape(n, len(KEYPOINTS), 2)
    body25 = np.full((n, BODY_25.n_keypoints, 3), np.nan)
    body25[..., 2] = 0.0
    for j, name in enumerate(KEYPOINTS):
        if name in BODY_25.names:
            i = BODY_25.names.index(name)
            body25[:, i, :2] = uv[:, j]
            body25[:, i, 2] = CONFIDENCE
    return PoseResult(body25, BODY_25, source, keypoints.rate_hz)


def write_keypoint_upload(
    keypoints: MarkerTrajectories, camera: Camera, path: Path, source: str
) -> Path:
    """One camera's :func:`keypoints_2d`, written as the NPZ an upload carries."""
    write_keypoints_npz(path, keypoints_2d(keypoints, camera, source))
    return path
