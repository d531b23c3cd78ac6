"""`markerflow calibrate intrinsics|extrinsics|import` on rendered checkerboards."""

from __future__ import annotations

import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pipeline.calibration.checkerboard import board_points_m
from pipeline.camera import Camera, load_cameras, save_cameras
from services.cli.calibrate_cmd import calibrate_app
from tests.pipeline.sample_data import demo_file
from tests.pipeline.scenes import (
    BOARD,
    DIST_TRUE,
    FLOOR,
    K_TRUE,
    SQUARE_M,
    H,
    W,
    board_rays,
    make_camera,
    render_board,
)

runner = CliRunner()
app = typer.Typer()  # the lead wires calibrate_app into services.cli.main
app.add_typer(calibrate_app, name="calibrate")


@pytest.fixture(scope="module")
def rays() -> tuple[np.ndarray, np.ndarray]:
    return board_rays()


@pytest.fixture(scope="module")
def board_frames(rays: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
    """12 views of the board, all of it inside the image."""
    rng = np.random.default_rng(1)
    obj = board_points_m(BOARD, SQUARE_M * 1000)
    frames = []
    while len(frames) < 12:
        rvec = np.r_[rng.uniform(-0.6, 0.6, 2), rng.uniform(-0.3, 0.3)]
        R = cv2.Rodrigues(rvec)[0]
        z = rng.uniform(1.2, 2.2)
        u, v = rng.uniform([0.2 * W, 0.2 * H], [0.8 * W, 0.8 * H])
        centre = np.array([(u - K_TRUE[0, 2]) / K_TRUE[0, 0], (v - K_TRUE[1, 2]) / K_TRUE[1, 1], 1])
        t = centre * z - R @ obj.mean(axis=0)
        uv = cv2.projectPoints(obj, rvec, t, K_TRUE, DIST_TRUE)[0].reshape(-1, 2)
        if uv.min() < 20 or uv[:, 0].max() > W - 20 or uv[:, 1].max() > H - 20:
            continue
        frames.append(render_board(rays, R, t))
    return frames


def blank() -> np.ndarray:
    return np.full((H, W), 128, np.uint8)


def write_images(folder: Path, frames: list[np.ndarray]) -> str:
    folder.mkdir()
    for i, frame in enumerate(frames):
        assert cv2.imwrite(str(folder / f"frame_{i:03d}.png"), frame)
    return str(folder / "*.png")


def write_video(path: Path, frames: list[np.ndarray], repeat: int = 1) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (W, H))
    assert writer.isOpened()
    for frame in frames:
        for _ in range(repeat):
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def error_lines(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith("error:")]


def assert_close_to_truth(camera: Camera) -> None:
    K = camera.K
    assert abs(K[0, 0] / K_TRUE[0, 0] - 1) < 0.02 and abs(K[1, 1] / K_TRUE[1, 1] - 1) < 0.02
    assert np.abs(K[:2, 2] - K_TRUE[:2, 2]).max() < 5
    assert camera.image_size == (W, H)


def test_intrinsics_from_images(tmp_path: Path, board_frames: list[np.ndarray]) -> None:
    pattern = write_images(tmp_path / "cam1", board_frames + [blank()])
    out = tmp_path / "calib" / "cam1.json"
    args = ["calibrate", "intrinsics", "--camera", "cam1", "--images", pattern,
            "--min-boards", "8", "-o", str(out)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "found in 12 of 13 frames" in result.output
    assert "no board in: frame_012.png" in result.output
    assert "rms reprojection error" in result.output
    (camera,) = load_cameras(out)
    assert camera.name == "cam1" and camera.dist.shape == (5,)
    assert_close_to_truth(camera)
    np.testing.assert_array_equal(camera.R, np.eye(3))


def test_intrinsics_from_video(tmp_path: Path, board_frames: list[np.ndarray]) -> None:
    video = write_video(tmp_path / "board.mp4", board_frames, repeat=3)
    out = tmp_path / "cam2.json"
    args = ["calibrate", "intrinsics", "--camera", "cam2", "--video", str(video),
            "--every-n", "3", "--min-boards", "8", "-o", str(out)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "found in 12 of 12 frames" in result.output
    (camera,) = load_cameras(out)
    assert camera.name == "cam2"
    assert_close_to_truth(camera)


def test_too_few_boards_is_one_clear_line(tmp_path: Path, board_frames: list[np.ndarray]) -> None:
    pattern = write_images(tmp_path / "cam1", board_frames[:3] + [blank()] * 7)
    out = tmp_path / "cam1.json"
    result = runner.invoke(
        app, ["calibrate", "intrinsics", "--camera", "cam1", "--images", pattern, "-o", str(out)]
    )
    assert result.exit_code == 1
    (line,) = error_lines(result.output)
    assert line.startswith(
        "error: board found in 3 of 10 frames of cam1; is the board 11x8 inner corners?"
    )
    assert "Traceback" not in result.output and not out.exists()


def test_wrong_board_size_is_the_same_clear_line(
    tmp_path: Path, board_frames: list[np.ndarray]
) -> None:
    pattern = write_images(tmp_path / "cam1", board_frames[:4])
    args = ["calibrate", "intrinsics", "--camera", "cam1", "--images", pattern,
            "--board", "9x6", "--min-boards", "3", "-o", str(tmp_path / "cam1.json")]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 1
    (line,) = error_lines(result.output)
    assert "board found in 0 of 4 frames of cam1; is the board 9x6 inner corners?" in line


def test_bad_options_are_usage_errors(tmp_path: Path) -> None:
    out = str(tmp_path / "c.json")
    base = ["calibrate", "intrinsics", "--camera", "cam1", "-o", out]
    result = runner.invoke(app, base + ["--images", "x/*.png", "--board", "11by8"])
    assert result.exit_code == 2 and "COLSxROWS" in result.output
    result = runner.invoke(app, base)  # neither --images nor --video
    assert result.exit_code == 2 and "exactly one of" in result.output
    result = runner.invoke(app, base + ["--images", str(tmp_path / "none" / "*.png")])
    assert result.exit_code == 1 and error_lines(result.output)[0].startswith(
        "error: cam1: no images match"
    )


@pytest.fixture
def floor_rig(tmp_path: Path) -> list[Camera]:
    """Two true cameras and their intrinsics-only JSON files, cam0.json and cam1.json."""
    truth = [
        make_camera("cam0", (0.3, 1.6, -1.6), (0.3, 0.0, 0.21)),
        make_camera("cam1", (-1.0, 1.7, -1.2), (0.3, 0.0, 0.21)),
    ]
    for cam in truth:
        save_cameras(tmp_path / f"{cam.name}.json", [cam.with_extrinsics(np.eye(3), np.zeros(3))])
    return truth


def intrinsics_args(folder: Path) -> list[str]:
    return ["--intrinsics", str(folder / "cam0.json"), "--intrinsics", str(folder / "cam1.json")]


def test_extrinsics_from_an_image_and_a_video(
    tmp_path: Path, rays: tuple[np.ndarray, np.ndarray], floor_rig: list[Camera]
) -> None:
    cam0, cam1 = floor_rig
    assert cv2.imwrite(str(tmp_path / "cam0.png"), render_board(rays, cam0.R @ FLOOR, cam0.t))
    video = write_video(tmp_path / "cam1.mp4", [render_board(rays, cam1.R @ FLOOR, cam1.t)], 2)
    out = tmp_path / "calibration.json"
    args = ["calibrate", "extrinsics", *intrinsics_args(tmp_path),
            "--image", f"cam0={tmp_path / 'cam0.png'}", "--video", f"cam1={video}",
            "--placement", "floor", "-o", str(out)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "on the floor" in result.output
    lines = [line.split() for line in result.output.splitlines() if "position" in line]
    assert [(w[0], w[6], w[8]) for w in lines] == [("cam0", "+0.300", "+1.599"),
                                                   ("cam1", "-1.001", "+1.700")]  # fmt: skip
    got = load_cameras(out)
    assert [c.name for c in got] == ["cam0", "cam1"]
    assert np.linalg.norm(got[0].centre_m - cam0.centre_m) < 0.005  # 5 mm
    assert np.linalg.norm(got[1].centre_m - cam1.centre_m) < 0.01  # 10 mm through MPEG-4
    for truth, cam in zip(floor_rig, got, strict=True):
        np.testing.assert_allclose(cam.K, truth.K)
        assert np.degrees(np.arccos(np.clip((np.trace(cam.R.T @ truth.R) - 1) / 2, -1, 1))) < 0.2


def test_extrinsics_needs_a_view_of_every_camera(tmp_path: Path, floor_rig: list[Camera]) -> None:
    assert cv2.imwrite(str(tmp_path / "cam0.png"), blank())
    base = ["calibrate", "extrinsics", "-o", str(tmp_path / "c.json"), *intrinsics_args(tmp_path)]
    result = runner.invoke(app, base + ["--image", f"cam0={tmp_path / 'cam0.png'}"])
    assert result.exit_code == 1
    assert error_lines(result.output) == [
        "error: no --image or --video of the board for camera(s) ['cam1']"
    ]
    result = runner.invoke(app, base + ["--image", "cam9=x.png"])
    assert result.exit_code == 1 and "['cam9']" in error_lines(result.output)[0]
    both = [f"cam0={tmp_path / 'cam0.png'}", f"cam1={tmp_path / 'cam0.png'}"]
    result = runner.invoke(app, base + ["--image", both[0], "--image", both[1]])
    assert result.exit_code == 1
    assert error_lines(result.output) == [
        "error: board 11x8 not found in the extrinsics image of cam0; make sure the whole board "
        "is visible, lit evenly and not cut off"
    ]


def test_import_toml_and_opencap(tmp_path: Path) -> None:
    truth = [
        make_camera("Cam0", (0.3, 1.6, -1.8), (0.3, 0, 0.2)),
        make_camera("Cam1", (-1.5, 1.5, -1.0), (0.3, 0, 0.2)),
    ]
    sections = [
        f'[cam_{i}]\nname = "{c.name}"\nsize = [{W}.0, {H}.0]\nmatrix = {c.K.tolist()}\n'
        f"distortions = {c.dist.tolist()}\nrotation = {cv2.Rodrigues(c.R)[0].ravel().tolist()}\n"
        f"translation = {c.t.tolist()}\n"
        for i, c in enumerate(truth)
    ]
    toml = tmp_path / "Calib.toml"
    toml.write_text("\n".join(sections) + "\n[metadata]\nadjusted = false\n")
    out = tmp_path / "from_toml.json"
    args = ["calibrate", "import", "--toml", str(toml), "--source-up", "y", "-o", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    for want, got in zip(truth, load_cameras(out), strict=True):
        assert got.name == want.name
        np.testing.assert_allclose(got.centre_m, want.centre_m, atol=1e-9)

    specs = []
    for cam in truth:
        params = {
            "intrinsicMat": cam.K.copy(),
            "distortion": cam.dist[None].copy(),
            "imageSize": np.array([[H], [W]], float),
            "rotation": cam.R @ FLOOR,
            "translation": cam.t[:, None] * 1000.0,
        }
        path = tmp_path / f"{cam.name}.pickle"
        path.write_bytes(pickle.dumps(params))
        specs += ["--opencap", f"{cam.name}={path}"]
    out = tmp_path / "from_opencap.json"
    result = runner.invoke(
        app, ["calibrate", "import", *specs, "--placement", "floor", "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    for want, got in zip(truth, load_cameras(out), strict=True):
        np.testing.assert_allclose(got.centre_m, want.centre_m, atol=1e-9)
    result = runner.invoke(app, ["calibrate", "import", *specs, "-o", str(out)])
    assert result.exit_code == 2 and "--placement" in result.output


def test_import_qualisys_demo(tmp_path: Path) -> None:
    qca = demo_file("Calib.qca.txt")
    out = tmp_path / "calibration.json"
    result = runner.invoke(app, ["calibrate", "import", "--qca", str(qca), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "4 camera(s)" in result.output
    assert [c.name for c in load_cameras(out)] == ["cam01", "cam02", "cam03", "cam04"]
    result = runner.invoke(
        app, ["calibrate", "import", "--qca", str(qca), "--toml", str(qca), "-o", str(out)]
    )
    assert result.exit_code == 2 and "exactly one" in result.output
