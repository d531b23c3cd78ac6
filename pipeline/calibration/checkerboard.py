"""Checkerboard calibration: intrinsics from many board views, extrinsics from one.

Checkerboard frame (``board=(cols, rows)`` inner corners, as OpenCV counts them): corner
``k = r * cols + c`` sits at ``(c, r, 0) * square``, in the order findChessboardCornersSB
returns, which follows the square colours, so every camera that sees the printed side gets
the same frame. Z = X x Y points into the board, away from the cameras.

Board placement -> Y-up world (``board_to_world``), origin at the first inner corner:

* ``"floor"``: Y = the board normal towards the cameras (up), X = board X, Z = X x Y.
* ``"wall"`` (board on the back wall, facing the cameras): Z = the board normal towards the
  cameras, Y = whichever of +-board X, +-board Y points most nearly up in the cameras'
  images (so a board hung sideways or upside down still gives Y up), X = Y x Z. The origin
  stays at the corner's height; Y = 0 is not the floor.

Cameras and the world frame: ``pipeline.camera``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from pipeline.camera import Camera, to_world
from pipeline.errors import CalibrationError, InputShapeError

Placement = Literal["floor", "wall"]

_DETECT_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY


def board_to_world(placement: Placement, board_cameras: Sequence[Camera]) -> np.ndarray:
    """``(3, 3)`` rotation ``p_world = M @ p_board`` for the placement (module docstring).

    ``board_cameras`` hold extrinsics in the board frame; they decide which side of the board
    faces the cameras and, on a wall, which board axis is up.
    """
    if placement not in ("floor", "wall"):
        raise ValueError(f"placement must be 'floor' or 'wall', got {placement!r}")
    side = np.array([np.sign(c.centre_m[2]) for c in board_cameras])
    if np.any(side == 0) or np.any(side != side[0]):
        names = [c.name for c, s in zip(board_cameras, side, strict=True) if s != side[0]]
        raise CalibrationError(
            f"cameras {names} see the board from the other side than {board_cameras[0].name}; "
            "the corner order differs between cameras, use an asymmetric board (e.g. 11x8)"
        )
    normal = np.array([0.0, 0.0, side[0]])
    if placement == "floor":
        x, y = np.array([1.0, 0.0, 0.0]), normal
        return np.stack([x, y, np.cross(x, y)])
    up = -sum(c.R[1] for c in board_cameras)  # image "up" (-y) in board coordinates
    axes = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    y = axes[np.argmax(axes @ up)]
    return np.stack([np.cross(y, normal), y, normal])


@dataclass(frozen=True, eq=False)
class IntrinsicsResult:
    """``camera`` has R = I, t = 0; ``frames_used`` index the images where the board was found."""

    camera: Camera
    rms_px: float
    frames_used: tuple[int, ...]
    n_frames: int


@dataclass(frozen=True, eq=False)
class ExtrinsicsResult:
    """Cameras in the Y-up world; ``rms_px`` per camera; ``world_from_board`` (3, 3)."""

    cameras: tuple[Camera, ...]
    rms_px: tuple[float, ...]
    world_from_board: np.ndarray


def board_points_m(board: tuple[int, int], square_mm: float) -> np.ndarray:
    """``(cols * rows, 3)`` inner-corner positions in the board frame, metres."""
    cols, rows = board
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2)
    return np.hstack([grid, np.zeros((len(grid), 1))]) * (square_mm / 1000.0)


def _gray(image: np.ndarray, what: str) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise InputShapeError(
            f"{what}: expected a uint8 (H, W) or (H, W, 3) BGR image, got {img.dtype} {img.shape}"
        )
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img


def _find_board(gray: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    found, corners = cv2.findChessboardCornersSB(gray, board, flags=_DETECT_FLAGS)
    return corners.reshape(-1, 2).astype(np.float64) if found else None


def calibrate_intrinsics(
    images: Iterable[np.ndarray],
    camera_name: str = "cam",
    board: tuple[int, int] = (11, 8),
    square_mm: float = 60.0,
    min_boards: int = 10,
    rational_model: bool = False,
) -> IntrinsicsResult:
    """Intrinsics from checkerboard frames ``(H, W[, 3])`` uint8 of one camera.

    ``board`` counts inner corners. ``rational_model`` fits OpenCV's 8 coefficients
    instead of 5. Raises CalibrationError when the board is found in fewer than ``min_boards``.
    """
    if min_boards < 3:
        raise ValueError(f"min_boards must be at least 3, got {min_boards}")
    obj = board_points_m(board, square_mm).astype(np.float32)
    object_points, image_points, used = [], [], []
    size: tuple[int, int] | None = None
    n = 0
    for n, image in enumerate(images, start=1):
        gray = _gray(image, f"{camera_name} frame {n - 1}")
        if size is None:
            size = (gray.shape[1], gray.shape[0])
        elif size != (gray.shape[1], gray.shape[0]):
            raise InputShapeError(
                f"{camera_name} frame {n - 1} is {gray.shape[1]}x"
                f"{gray.shape[0]}, the first frame {size[0]}x{size[1]}"
            )
        corners = _find_board(gray, board)
        if corners is not None:
            object_points.append(obj)
            image_points.append(corners.astype(np.float32))
            used.append(n - 1)
    if size is None or len(used) < min_boards:
        raise CalibrationError(
            f"board found in {len(used)} of {n} frames of {camera_name}; is the board "
            f"{board[0]}x{board[1]} inner corners? Record the whole board, in focus, in at "
            f"least {min_boards} poses"
        )
    flags = cv2.CALIB_RATIONAL_MODEL if rational_model else 0
    rms, K, dist, _, _ = cv2.calibrateCamera(
        object_points, image_points, size, None, None, flags=flags
    )
    camera = Camera(
        camera_name, K, np.ravel(dist)[: 8 if rational_model else 5], size, np.eye(3), np.zeros(3)
    )
    return IntrinsicsResult(camera, float(rms), tuple(used), n)


def calibrate_extrinsics(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    placement: Placement,
    board: tuple[int, int] = (11, 8),
    square_mm: float = 60.0,
) -> ExtrinsicsResult:
    """Extrinsics from one image per camera of a board on the floor or back wall.

    ``images[c]`` is camera ``c``'s view (same size as its calibration); ``cameras`` carry
    the intrinsics. All cameras get one Y-up world frame (module docstring).
    """
    if len(images) != len(cameras) or not cameras:
        raise InputShapeError(
            f"need one image per camera, got {len(images)} images for {len(cameras)} cameras"
        )
    obj = board_points_m(board, square_mm)
    board_cams, rms = [], []
    for image, cam in zip(images, cameras, strict=True):
        gray = _gray(image, f"{cam.name} extrinsics image")
        if (gray.shape[1], gray.shape[0]) != cam.image_size:
            raise InputShapeError(
                f"{cam.name}: extrinsics image is {gray.shape[1]}x"
                f"{gray.shape[0]}, intrinsics are for {cam.image_size}"
            )
        corners = _find_board(gray, board)
        if corners is None:
            raise CalibrationError(
                f"board {board[0]}x{board[1]} not found in the extrinsics image of {cam.name}; "
                "make sure the whole board is visible, lit evenly and not cut off"
            )
        ok, rvec, tvec = cv2.solvePnP(obj, corners, cam.K, cam.dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            raise CalibrationError(f"{cam.name}: solvePnP failed on the extrinsics board")
        rvec, tvec = cv2.solvePnPRefineLM(obj, corners, cam.K, cam.dist, rvec, tvec)
        board_cam = cam.with_extrinsics(cv2.Rodrigues(rvec)[0], tvec.ravel())
        err = board_cam.project(obj) - corners
        rms.append(float(np.sqrt(np.mean(np.sum(err**2, axis=1)))))
        board_cams.append(board_cam)
    world_from_board = board_to_world(placement, board_cams)
    world_cams = tuple(to_world(c, world_from_board) for c in board_cams)
    return ExtrinsicsResult(world_cams, tuple(rms), world_from_board)
