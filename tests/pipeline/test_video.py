from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.calibration.qualisys import load_qca
from pipeline.errors import VideoError
from pipeline.video import check_matches_calibration, probe_video, read_frames
from tests.pipeline.sample_data import demo_file


def _mp4(path: Path, n: int = 12, size: tuple[int, int] = (64, 48), fps: float = 30.0) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    for i in range(n):
        frame = np.full((size[1], size[0], 3), 10 * i, dtype=np.uint8)
        writer.write(frame)
    writer.release()
    return path


def test_probe_and_read(tmp_path: Path) -> None:
    info = probe_video(_mp4(tmp_path / "a.mp4"), "cam0")
    assert (info.width, info.height, info.frame_count, info.rotation_deg) == (64, 48, 12, 0)
    assert info.fps == pytest.approx(30.0)
    frames = list(read_frames(tmp_path / "a.mp4"))
    assert len(frames) == 12 and frames[0].shape == (48, 64, 3)
    assert frames[-1].mean() > frames[0].mean()


def test_corrupt_and_truncated(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(np.random.default_rng(0).bytes(5000))
    with pytest.raises(VideoError, match="cam1"):
        probe_video(bad, "cam1")
    good = _mp4(tmp_path / "b.mp4").read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(good[: len(good) // 3])
    with pytest.raises(VideoError):
        probe_video(cut, "cam1")
    with pytest.raises(VideoError, match="no video file"):
        probe_video(tmp_path / "none.mp4", "cam1")


def test_size_must_match_calibration(tmp_path: Path) -> None:
    info = probe_video(_mp4(tmp_path / "a.mp4"), "cam0")
    check_matches_calibration(info, (64, 48), "cam0")
    with pytest.raises(VideoError, match="calibrated at 48x64"):
        check_matches_calibration(info, (48, 64), "cam0")


def test_codec_padding_is_accepted_with_a_note(tmp_path: Path) -> None:
    info = probe_video(_mp4(tmp_path / "a.mp4", n=2, size=(800, 600)), "cam0")
    note = check_matches_calibration(info, (800, 608), "cam0")
    assert note is not None and "800x600" in note and "800x608" in note and "padding" in note
    assert check_matches_calibration(info, (816, 592), "cam0") is not None
    for other in ((800, 617), (817, 600), (600, 800)):  # past 16 px or 2%, or turned
        with pytest.raises(VideoError, match=f"calibrated at {other[0]}x{other[1]}"):
            check_matches_calibration(info, other, "cam0")


def test_pose2sim_demo_videos_against_their_calibration() -> None:
    """Two of the demo's videos are 1080 px wide where the calibration says 1088."""
    cameras = load_qca(demo_file("Calib.qca.txt"))
    notes = {}
    for cam in cameras:
        info = probe_video(demo_file(f"videos/{cam.name}.mp4"), cam.name)
        notes[cam.name] = check_matches_calibration(info, cam.image_size, cam.name)
    assert notes["cam03"] is None and notes["cam04"] is None
    assert "1080x1920" in notes["cam01"] and "1088x1920" in notes["cam01"]
    assert notes["cam02"] is not None
