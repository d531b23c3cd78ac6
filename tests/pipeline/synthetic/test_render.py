import colorsys
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.errors import InputShapeError, VideoError
from pipeline.markers import KEYPOINTS
from pipeline.synthetic.render import (
    PALETTE_BGR,
    RenderConfig,
    background_image,
    draw_disks,
    keypoint_positions,
    project_disks,
    render_frames,
    render_rig,
    truth_indices,
    write_video,
)
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.trajectories import MarkerTrajectories
from pipeline.video import probe_video, read_frames

SIZE = (320, 180)


@pytest.fixture(scope="module")
def walk() -> MarkerTrajectories:
    return synthesize_trial("walk", 2, duration_s=0.5).keypoints


def test_truth_indices_shift_by_the_offset() -> None:
    np.testing.assert_array_equal(truth_indices(5, 0), [0, 1, 2, 3, 4])
    # Started 2 frames early: the first two frames hold the first pose.
    np.testing.assert_array_equal(truth_indices(5, 2), [0, 0, 0, 1, 2, 3, 4])
    # Started 2 frames late: frame 0 shows truth frame 2.
    np.testing.assert_array_equal(truth_indices(5, -2), [2, 3, 4])
    with pytest.raises(InputShapeError):
        truth_indices(3, -3)


def test_palette_is_distinct_and_saturated() -> None:
    assert PALETTE_BGR.shape == (len(KEYPOINTS), 3) and PALETTE_BGR.dtype == np.uint8
    assert np.all(PALETTE_BGR.max(axis=1) == 255) and np.all(PALETTE_BGR.min(axis=1) == 0)
    hues = np.array([colorsys.rgb_to_hsv(*(c[::-1] / 255))[0] * 360 for c in PALETTE_BGR])
    gap = np.abs((hues[:, None] - hues[None] + 180) % 360 - 180)
    np.fill_diagonal(gap, 360)
    assert gap.min() == pytest.approx(18, abs=0.6)
    k = {n: i for i, n in enumerate(KEYPOINTS)}
    for a, b in [("RHeel", "RAnkle"), ("RBigToe", "RSmallToe"), ("LHip", "midHip")]:
        assert gap[k[a], k[b]] >= 89, (a, b)


def test_background_is_neutral_low_contrast_and_seeded() -> None:
    bg = background_image(SIZE, seed=3)
    assert bg.shape == (180, 320, 3) and bg.dtype == np.uint8
    assert np.all(bg[..., 0] == bg[..., 1]) and np.all(bg[..., 1] == bg[..., 2])
    assert 5 < bg[..., 0].std() < 15
    np.testing.assert_array_equal(bg, background_image(SIZE, seed=3))
    assert not np.array_equal(bg, background_image(SIZE, seed=4))
    plain = background_image(SIZE, config=RenderConfig(texture_amplitude=0))
    assert np.all(plain == 96)


def test_disks_are_the_camera_projection_scaled_by_depth(walk: MarkerTrajectories) -> None:
    cam = virtual_rig(2).cameras[0]
    pos = keypoint_positions(walk)
    uv, radius, depth = project_disks(cam, pos)
    assert uv.shape == (walk.n_frames, 20, 2) and radius.shape == depth.shape == uv.shape[:2]
    np.testing.assert_allclose(uv.reshape(-1, 2), cam.project(pos.reshape(-1, 3)))
    cam_z = (pos @ cam.R.T + cam.t)[..., 2]
    np.testing.assert_allclose(depth, cam_z)
    expected = np.maximum(cam.K[0, 0] * RenderConfig().disk_radius_m / cam_z, 3.0)
    np.testing.assert_allclose(radius, expected)
    small = virtual_rig(2, resolution=SIZE).cameras[0]
    assert np.nanmin(project_disks(small, pos)[1]) == 3.0  # clamped
    behind = pos.copy()
    behind[:, 0] = 2 * cam.centre_m - (pos[:, 0] - cam.centre_m)  # mirrored behind the camera
    assert np.isnan(project_disks(cam, behind)[0][:, 0]).all()


def test_nearer_disks_are_drawn_last() -> None:
    bg = background_image(SIZE, config=RenderConfig(texture_amplitude=0))
    uv = np.full((20, 2), np.nan)
    radius, depth = np.full(20, np.nan), np.full(20, np.nan)
    uv[[0, 1]] = [[100.0, 90.0], [103.0, 90.0]]
    radius[[0, 1]] = 6.0
    for near, far in [(0, 1), (1, 0)]:
        depth[near], depth[far] = 2.0, 3.0
        img = draw_disks(bg, uv, radius, depth)
        np.testing.assert_array_equal(img[90, 101], PALETTE_BGR[near])
    assert np.all(img[:, :80] == 96)  # nothing else drawn


def test_render_rig_writes_mp4_files_with_offsets(tmp_path: Path, walk) -> None:
    rig = virtual_rig(2, resolution=SIZE)
    infos = render_rig(tmp_path, rig, walk, seed=2)
    assert set(infos) == {"cam0", "cam1"}
    for cam, offset in zip(rig.cameras, rig.offsets_frames, strict=True):
        path = tmp_path / f"{cam.name}.mp4"
        assert path.is_file() and infos[cam.name].path == path
        cap = cv2.VideoCapture(str(path))
        assert cap.isOpened()
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(60.0)
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == walk.n_frames + offset
        cap.release()
        frames = list(read_frames(path))
        assert len(frames) == walk.n_frames + offset and frames[0].shape == (180, 320, 3)
        info = probe_video(path)
        assert (info.width, info.height) == SIZE
    assert not list(tmp_path.glob(".*"))  # no temporary files left


def test_rendered_frames_are_lazy_and_checked(walk) -> None:
    cam = virtual_rig(2, resolution=SIZE).cameras[0]
    pos = keypoint_positions(walk)
    frames = render_frames(cam, pos, offset_frames=-3)
    assert sum(1 for _ in frames) == walk.n_frames - 3
    with pytest.raises(InputShapeError):
        next(render_frames(cam, pos[:, :5]))
    with pytest.raises(InputShapeError):
        keypoint_positions(walk.select(KEYPOINTS[:3]))


def test_video_errors(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match="no video file"):
        probe_video(tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video")
    with pytest.raises(VideoError):
        list(read_frames(junk))
    with pytest.raises(VideoError, match="even"):
        write_video(tmp_path / "odd.mp4", iter([]), 60.0, (321, 180))
