"""The stub detector, scored on real mp4v files rendered from synthetic trials."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import FrameError
from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import read_keypoints_npz, write_keypoints_npz
from pipeline.pose.layouts import BODY_25
from pipeline.pose.result import PoseEstimator, PoseResult
from pipeline.pose.stub import BODY25_INDEX, StubConfig, StubDetector, detect_disks
from pipeline.stage_configs import SyncConfig
from pipeline.sync.velocity import synchronize
from pipeline.synthetic.render import (
    RenderConfig,
    background_image,
    disk_overlaps,
    keypoint_positions,
    project_disks,
    render_frames,
    render_rig,
    truth_indices,
    write_video,
)
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial

SIZE = (320, 180)


@pytest.fixture(scope="module")
def walk_session(tmp_path_factory: pytest.TempPathFactory):
    """A 1 s walk rendered by a 2-camera rig (cam1 offset non-zero), detected from the files."""
    trial = synthesize_trial("walk", 1, duration_s=1.0)
    rig = virtual_rig(1, resolution=SIZE)
    assert rig.offsets_frames[1] != 0
    infos = render_rig(tmp_path_factory.mktemp("walk"), rig, trial.keypoints, seed=1)
    results = {name: StubDetector().estimate_video(info.path) for name, info in infos.items()}
    return trial, rig, results


def truth_view(camera, positions: np.ndarray, offset: int):
    """Projections, radii and the clear (in the image, no nearer disk within 3 px) mask of
    what the camera's frames show when started ``offset`` frames early."""
    uv, radius, depth = project_disks(camera, positions[truth_indices(len(positions), offset)])
    touched, covered = disk_overlaps(uv, radius, depth, margin_px=3.0)
    w, h = camera.image_size
    inside = np.all(
        (uv > radius[..., None] + 2) & (uv < np.array([w, h]) - radius[..., None] - 3), -1
    )
    return uv, inside & ~touched, covered


def test_recovers_keypoints_from_the_video_alone(walk_session) -> None:
    trial, rig, results = walk_session
    pos = keypoint_positions(trial.keypoints)
    for cam, offset in zip(rig.cameras, rig.offsets_frames, strict=True):
        result = results[cam.name]
        assert isinstance(result, PoseResult) and result.layout is BODY_25
        assert result.fps == pytest.approx(60.0) and result.n_frames == len(pos) + offset
        ours = result.to_markerflow()
        uv, clear, _ = truth_view(cam, pos, offset)
        assert clear.sum() > 0.5 * clear.size
        err = np.linalg.norm(ours[..., :2] - uv, axis=-1)[clear]
        # 3 px disks whose 4:2:0 chroma blends with a neighbour's may fall below
        # min_confidence; such a rare miss is not an error.
        assert np.isfinite(err).mean() > 0.99, "clear disks were missed"
        # midHip comes from the hips in to_markerflow; judge the raw detections as well.
        raw = result.keypoints[:, list(BODY25_INDEX)]
        raw_err = np.linalg.norm(raw[..., :2] - uv, axis=-1)[clear]
        assert np.nanmedian(raw_err) < 0.3 and np.nanpercentile(raw_err, 95) < 1.0, cam.name
        assert np.abs(np.nanmean((raw[..., :2] - uv)[clear], axis=0)).max() < 0.1  # no bias
        assert np.median(raw[..., 2][clear]) > 0.5
        assert np.nanmedian(err) < 0.4


def test_the_offset_shift_is_what_aligns_detections(walk_session) -> None:
    trial, rig, results = walk_session
    pos = keypoint_positions(trial.keypoints)
    cam, offset = rig.cameras[1], rig.offsets_frames[1]
    raw = results[cam.name].keypoints[:, list(BODY25_INDEX)]
    errors = {}
    for assumed in (offset, 0, -offset):
        n = min(len(raw), len(pos) + assumed)
        uv, clear, _ = truth_view(cam, pos, assumed)
        err = np.linalg.norm(raw[:n, :, :2] - uv[:n], axis=-1)
        errors[assumed] = np.nanmedian(err[clear[:n]])
    assert errors[offset] < 0.3 and min(errors[0], errors[-offset]) > 1.0


def test_sync_finds_the_true_offset_from_detections(tmp_path: Path) -> None:
    # A squat (pipeline.sync.velocity's speed signal is unreliable on walks seen from +-45 deg) at
    # 640x360 (at 320x180 a slow squat moves < 0.5 px a frame: detection noise dominates).
    trial = synthesize_trial("squat", 2, duration_s=2.0)
    rig = virtual_rig(2, resolution=(640, 360))
    assert rig.offsets_frames[1] != 0
    infos = render_rig(tmp_path, rig, trial.keypoints, seed=2)
    kp = [StubDetector().estimate_video(infos[name].path).to_markerflow() for name in rig.names]
    found = synchronize(
        [k[..., :2] for k in kp], [k[..., 2] for k in kp], SyncConfig(max_lag_frames=15)
    )
    assert found.offsets_frames == rig.offsets_frames


def _one_pose_video(tmp_path: Path, move) -> tuple[Path, object, np.ndarray]:
    """5 frames of the static pose with keypoints moved by ``move(camera, pos)``."""
    static = synthesize_trial("static", 0, duration_s=0.1)
    cam = virtual_rig(0, resolution=SIZE).cameras[0]
    pos = keypoint_positions(static.keypoints)[:5].copy()
    move(cam, pos)
    cfg = RenderConfig()
    frames = render_frames(cam, pos, 0, background_image(SIZE, 0, cfg), cfg)
    path = write_video(tmp_path / "pose.mp4", frames, 60.0, SIZE).path
    return path, cam, pos


def _behind(cam, pos: np.ndarray, hidden: str, front: str, depth_m: float, shift_px=0.0):
    """Put ``hidden`` on the ray through ``front`` (shifted sideways), ``depth_m`` farther."""
    i, j = KEYPOINTS.index(hidden), KEYPOINTS.index(front)
    ray = pos[:, j] - cam.centre_m
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    side = np.cross(ray, [0.0, 1.0, 0.0])
    dist = np.linalg.norm(pos[:, j] - cam.centre_m, axis=1, keepdims=True)
    pos[:, i] = pos[:, j] + ray * depth_m + side * shift_px * (dist + depth_m) / cam.K[0, 0]


def test_a_hidden_disk_is_missing(tmp_path: Path) -> None:
    path, cam, pos = _one_pose_video(tmp_path, lambda c, p: _behind(c, p, "LWrist", "RWrist", 0.3))
    kp = StubDetector().estimate_video(path).to_markerflow()
    hidden = KEYPOINTS.index("LWrist")
    assert truth_view(cam, pos, 0)[2][:, hidden].all()  # the truth agrees it is covered
    assert np.isnan(kp[:, hidden, :2]).all() and (kp[:, hidden, 2] == 0).all()
    others = [k for k in range(20) if KEYPOINTS[k] not in ("LWrist", "RWrist")]
    assert np.isfinite(kp[:, others, 0]).mean() > 0.7


def test_a_half_hidden_disk_has_low_confidence(tmp_path: Path) -> None:
    def move(cam, pos):  # 3 px radius disks: centres 3 px apart, about half hidden
        _behind(cam, pos, "LWrist", "RWrist", 0.3, shift_px=3.0)

    path, cam, pos = _one_pose_video(tmp_path, move)
    kp = StubDetector().estimate_video(path).keypoints[:, list(BODY25_INDEX)]
    uv, clear, _ = truth_view(cam, pos, 0)
    half = kp[:, KEYPOINTS.index("LWrist"), 2]
    assert np.all(half < 0.45) and np.median(kp[..., 2][clear]) > 0.55


def test_estimator_protocol_frames_and_files(tmp_path: Path, walk_session) -> None:
    _, rig, results = walk_session
    detector: PoseEstimator = StubDetector()
    blank = np.full((180, 320, 3), 96, np.uint8)
    result = detector.estimate([blank, blank])
    assert result.keypoints.shape == (2, 25, 3)
    assert np.isnan(result.keypoints[..., :2]).all() and (result.keypoints[..., 2] == 0).all()
    assert np.isnan(result.boxes).all()
    path = tmp_path / "cam0.npz"
    write_keypoints_npz(path, results["cam0"])
    back = read_keypoints_npz(path)
    np.testing.assert_array_equal(back.to_markerflow(), results["cam0"].to_markerflow())
    boxes = results["cam0"].boxes
    assert boxes.shape == (results["cam0"].n_frames, 4) and np.isfinite(boxes).all()


@pytest.mark.parametrize(
    "frame",
    [np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32), np.zeros((4, 4, 4))],
)
def test_bad_frames(frame: np.ndarray) -> None:
    with pytest.raises(FrameError):
        detect_disks(frame)
    with pytest.raises(FrameError):
        StubDetector().estimate([])


def test_tolerances_are_configurable() -> None:
    static = keypoint_positions(synthesize_trial("static", 0, duration_s=0.1).keypoints)
    frame = next(render_frames(virtual_rig(0, resolution=SIZE).cameras[0], static))
    assert np.isfinite(detect_disks(frame)[:, 0]).sum() >= 15
    assert np.isnan(detect_disks(frame, replace(StubConfig(), min_area_px=10_000))[:, 0]).all()
