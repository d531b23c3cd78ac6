import cv2
import numpy as np
import pytest

from pipeline.calibration.checkerboard import (
    board_points_m,
    calibrate_extrinsics,
    calibrate_intrinsics,
)
from pipeline.errors import CalibrationError, InputShapeError
from tests.pipeline.scenes import (
    BOARD,
    DIST_TRUE,
    FLOOR,
    K_TRUE,
    SQUARE_M,
    WALL,
    WALL_SIDEWAYS,
    H,
    W,
    board_rays,
    make_camera,
    render_board,
)


@pytest.fixture(scope="module")
def rays() -> tuple[np.ndarray, np.ndarray]:
    return board_rays()


def rotation_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def intrinsic_frames(rays: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    obj = board_points_m(BOARD, SQUARE_M * 1000)
    centre = obj.mean(axis=0)
    frames = []
    while len(frames) < 12:
        rvec = np.r_[rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.3, 0.3)]
        R = cv2.Rodrigues(rvec)[0]
        z = rng.uniform(1.2, 2.2)
        u, v = rng.uniform([0.2 * W, 0.2 * H], [0.8 * W, 0.8 * H])
        t = (
            np.array(
                [(u - K_TRUE[0, 2]) / K_TRUE[0, 0] * z, (v - K_TRUE[1, 2]) / K_TRUE[1, 1] * z, z]
            )
            - R @ centre
        )
        uv = cv2.projectPoints(obj, rvec, t, K_TRUE, DIST_TRUE)[0].reshape(-1, 2)
        if uv.min() < 20 or uv[:, 0].max() > W - 20 or uv[:, 1].max() > H - 20:
            continue
        frames.append(render_board(rays, R, t))
    return frames


def test_intrinsics_from_synthetic_boards(intrinsic_frames: list[np.ndarray]) -> None:
    result = calibrate_intrinsics(
        intrinsic_frames, camera_name="cam1", board=BOARD, square_mm=60.0, min_boards=8
    )
    K = result.camera.K
    assert result.n_frames == 12 and len(result.frames_used) == 12
    assert result.rms_px < 0.5
    assert abs(K[0, 0] / K_TRUE[0, 0] - 1) < 0.02 and abs(K[1, 1] / K_TRUE[1, 1] - 1) < 0.02
    assert np.abs(K[:2, 2] - K_TRUE[:2, 2]).max() < 5
    assert result.camera.dist.shape == (5,) and abs(result.camera.dist[0] - DIST_TRUE[0]) < 0.03


def test_too_few_boards(intrinsic_frames: list[np.ndarray]) -> None:
    blank = np.full((H, W), 128, np.uint8)
    frames = intrinsic_frames[:3] + [blank] * 7
    with pytest.raises(CalibrationError) as err:
        calibrate_intrinsics(frames, camera_name="cam1", board=BOARD)
    message = "board found in 3 of 10 frames of cam1; is the board 11x8 inner corners?"
    assert message in str(err.value)
    with pytest.raises(InputShapeError, match="frame 1"):
        calibrate_intrinsics([blank, blank[:100]], camera_name="cam1")


@pytest.mark.parametrize(
    ("placement", "world_from_board", "cameras"),
    [
        (
            "floor",
            FLOOR,
            [((0.3, 1.6, -1.6), (0.3, 0.0, 0.21)), ((-1.0, 1.7, -1.2), (0.3, 0.0, 0.21))],
        ),
        ("wall", WALL, [((1.6, -0.4, 1.8), (0.3, -0.21, 0.0))]),
        ("wall", WALL_SIDEWAYS, [((-1.4, -0.2, 1.8), (-0.21, -0.3, 0.0))]),
    ],
)
def test_extrinsics_from_one_board_image(
    rays: tuple[np.ndarray, np.ndarray],
    placement: str,
    world_from_board: np.ndarray,
    cameras: list[tuple[tuple[float, ...], tuple[float, ...]]],
) -> None:
    truth = [make_camera(f"cam{i}", c, tgt) for i, (c, tgt) in enumerate(cameras)]
    images = [render_board(rays, cam.R @ world_from_board, cam.t) for cam in truth]
    intrinsic_only = [cam.with_extrinsics(np.eye(3), np.zeros(3)) for cam in truth]
    result = calibrate_extrinsics(images, intrinsic_only, placement, board=BOARD)
    np.testing.assert_allclose(result.world_from_board, world_from_board, atol=1e-12)
    for cam, got, rms in zip(truth, result.cameras, result.rms_px, strict=True):
        assert np.linalg.norm(got.centre_m - cam.centre_m) < 0.005  # 5 mm
        assert rotation_deg(got.R, cam.R) < 0.1
        assert rms < 0.5


def test_extrinsics_board_not_found() -> None:
    cam = make_camera("cam3", (0, 1, -3), (0, 1, 0))
    with pytest.raises(CalibrationError, match="not found in the extrinsics image of cam3"):
        calibrate_extrinsics([np.full((H, W), 128, np.uint8)], [cam], "floor")
    with pytest.raises(InputShapeError, match="cam3"):
        calibrate_extrinsics([np.zeros((10, 10), np.uint8)], [cam], "floor")
