"""The synthetic camera rig shared by the camera and calibration tests."""

import numpy as np

from pipeline.camera import Camera

W, H = 960, 540
K_TRUE = np.array([[800.0, 0.0, 485.0], [0.0, 805.0, 265.0], [0.0, 0.0, 1.0]])
DIST_TRUE = np.array([-0.15, 0.08, 0.0005, -0.0003, 0.0])
#: board -> world for the documented conventions (columns: board X, Y, Z in the world).
FLOOR = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # Y into the world's +Z, Z down
WALL = np.diag([1.0, -1.0, -1.0])  # X right, Y down, Z into the wall
WALL_SIDEWAYS = np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]])  # board X points down


def look_at(centre: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera (R, t) of an upright camera at ``centre`` looking at ``target``."""
    z = (target - centre) / np.linalg.norm(target - centre)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return R, -R @ centre


def make_camera(name: str, centre: tuple[float, ...], target: tuple[float, ...]) -> Camera:
    R, t = look_at(np.array(centre, float), np.array(target, float))
    return Camera(name, K_TRUE, DIST_TRUE, (W, H), R, t)
