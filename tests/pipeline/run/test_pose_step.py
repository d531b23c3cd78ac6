"""The pose step stops at the camera whose input holds nobody (issue 27: a black video, an
all-NaN NPZ and 1e300 coordinates each ended in sync with "cannot reshape array of size 0")."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.camera import Camera
from pipeline.config import RunConfig
from pipeline.errors import KeypointFileError
from pipeline.run.pose_step import step_pose
from pipeline.session import Session, SubjectInfo, TrialSpec

W, H = 160, 120


def _cameras() -> tuple[Camera, ...]:
    K = np.array([[150.0, 0, W / 2], [0, 150.0, H / 2], [0, 0, 1]])
    return tuple(
        Camera(f"cam{i}", K, np.zeros(5), (W, H), np.eye(3), np.array([0.5 * i, 0.0, 3.0]))
        for i in range(2)
    )


def _session(tmp_path: Path, sources: dict[str, Path], kind: str) -> tuple[Session, TrialSpec]:
    trial = TrialSpec("walk", "dynamic", sources, kind)  # type: ignore[arg-type]
    return Session(tmp_path, SubjectInfo(1.75, 70.0), _cameras(), (trial,)), trial


def test_a_black_video_fails_its_pose_step_naming_the_camera(tmp_path: Path) -> None:
    path = tmp_path / "cam1.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (W, H))
    for _ in range(15):
        writer.write(np.zeros((H, W, 3), np.uint8))
    writer.release()
    session, trial = _session(tmp_path, {"cam0": path, "cam1": path}, "videos")
    config = RunConfig.from_dict({"pose": {"model": "stub"}})
    with pytest.raises(KeypointFileError) as caught:
        step_pose(session, trial, "cam1", tmp_path / "out", config)
    message = str(caught.value)
    assert message.startswith("camera cam1: no person is found in any of the 15 frames")
    assert "trial walk's video cam1.mp4" in message and "not black or empty" in message
    assert not (tmp_path / "out" / "walk" / "pose" / "cam1.npz").exists()


@pytest.mark.parametrize(
    ("fill", "words"),
    [
        ({"xy": np.nan}, "camera cam0: no person is found in any of the 20 frames"),
        ({"xy": 1e300}, "camera cam0, trial walk: up.npz: keypoint coordinates reach 1e+300"),
        ({"c": 0.0}, "camera cam0: no person is found"),
    ],
)
def test_keypoints_that_hold_nobody_fail_naming_the_camera(
    tmp_path: Path, fill: dict, words: str
) -> None:
    kp = np.random.default_rng(1).uniform(10, 100, (20, 26, 3))
    kp[..., 2] = fill.get("c", 0.9)
    if "xy" in fill:
        kp[..., :2] = fill["xy"]
    np.savez(tmp_path / "up.npz", keypoints=kp, layout="halpe-26", fps=30.0)
    session, trial = _session(tmp_path, {"cam0": tmp_path / "up.npz"}, "keypoints")
    with pytest.raises(KeypointFileError, match=words.replace("+", r"\+")):
        step_pose(session, trial, "cam0", tmp_path / "out", RunConfig())
