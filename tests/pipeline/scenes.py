"""The synthetic camera rig and checkerboard shared by the camera and calibration tests."""

import cv2
import numpy as np

from pipeline.camera import Camera
from pipeline.synthetic.rig import look_at as rig_look_at

W, H = 960, 540
K_TRUE = np.array([[800.0, 0.0, 485.0], [0.0, 805.0, 265.0], [0.0, 0.0, 1.0]])
DIST_TRUE = np.array([-0.15, 0.08, 0.0005, -0.0003, 0.0])
#: board -> world for the documented conventions (columns: board X, Y, Z in the world).
FLOOR = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])  # Y into the world's +Z, Z down
WALL = np.diag([1.0, -1.0, -1.0])  # X right, Y down, Z into the wall
WALL_SIDEWAYS = np.array([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]])  # board X points down
BOARD = (11, 8)  # inner corners
SQUARE_M = 0.06


def look_at(centre: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera (R, t) of an upright camera at ``centre`` looking at ``target``."""
    R = rig_look_at(centre, target)
    return R, -R @ centre


def make_camera(name: str, centre: tuple[float, ...], target: tuple[float, ...]) -> Camera:
    R, t = look_at(np.array(centre, float), np.array(target, float))
    return Camera(name, K_TRUE, DIST_TRUE, (W, H), R, t)


def board_rays() -> tuple[np.ndarray, np.ndarray]:
    """Undistorted normalized rays of a 2x2 supersampled pixel grid of the true camera."""
    off = np.array([-0.25, 0.25])
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    su, sv = np.meshgrid(off, off)
    pts = np.stack([u[..., None] + su.ravel(), v[..., None] + sv.ravel()], axis=-1)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    n = cv2.undistortPoints(pts.reshape(-1, 1, 2), K_TRUE, DIST_TRUE, criteria=crit)
    n = n.reshape(H, W, 4, 2).astype(np.float32)
    return n[..., 0], n[..., 1]


def render_board(rays: tuple[np.ndarray, np.ndarray], R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Ray-trace the board (pose board -> camera ``R``, ``t``) with a white border."""
    nx, ny = rays
    s = (R[:, 2] @ t) / (R[0, 2] * nx + R[1, 2] * ny + R[2, 2])
    x = (s * (R[0, 0] * nx + R[1, 0] * ny + R[2, 0]) - R[:, 0] @ t) / SQUARE_M
    y = (s * (R[0, 1] * nx + R[1, 1] * ny + R[2, 1]) - R[:, 1] @ t) / SQUARE_M
    cols, rows = BOARD
    front = s > 0
    squares = front & (x >= -1) & (x < cols) & (y >= -1) & (y < rows)
    border = front & (x >= -2) & (x < cols + 1) & (y >= -2) & (y < rows + 1)
    black = squares & ((np.floor(x) + np.floor(y)) % 2 == 1)
    value = np.where(black, 20.0, np.where(border, 250.0, 110.0))
    return value.mean(axis=-1).astype(np.uint8)


def look_at_up(centre: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """World -> camera rotation (OpenCV axes) of a camera at ``centre`` looking at ``target``,
    upright in a world whose up is ``up`` (for other tools' Z-up or Y-down frames)."""
    z = (target - centre) / np.linalg.norm(target - centre)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])
