"""A keypoint trial's session-level ``fps`` and ``layout``, and how the pose step uses them."""

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import Camera, save_cameras
from pipeline.config import RunConfig
from pipeline.errors import PipelineError, SessionError
from pipeline.pose.keypoint_files import read_keypoints_npz, write_keypoints_npz
from pipeline.pose.layouts import HALPE_26
from pipeline.pose.result import PoseResult
from pipeline.run.pose_step import step_pose
from pipeline.session import load_session


def _camera(name: str) -> Camera:
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return Camera(name, K, np.zeros(4), (1280, 720), np.eye(3), np.array([0.0, 0.0, 3.0]))


def _write(root: Path, trial: dict) -> Path:
    save_cameras(root / "calibration.json", [_camera("cam0"), _camera("cam1")])
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": 1.7, "mass_kg": 70.0},
        "calibration": "calibration.json",
        "trials": [{"name": "static", "kind": "static", **trial}],
    }
    (root / "session.json").write_text(json.dumps(doc))
    return root


def _json_folder(path: Path, frames: int) -> None:
    path.mkdir()
    rng = np.random.default_rng(0)
    for t in range(frames):
        kp = np.c_[rng.uniform(100, 600, (26, 2)), np.full(26, 0.9)]
        people = [{"pose_keypoints_2d": kp.ravel().tolist()}] if t else []
        (path / f"Static_cam_0{path.name[-1]}.{t:05d}.json").write_text(
            json.dumps({"people": people})
        )


def test_trial_fps_and_layout_reach_the_pose_step(tmp_path: Path) -> None:
    for cam in ("cam0", "cam1"):
        _json_folder(tmp_path / f"json_{cam}", 5)
    keypoints = {"cam0": "json_cam0", "cam1": "json_cam1"}
    session = load_session(
        _write(tmp_path, {"keypoints": keypoints, "fps": 60, "layout": "HALPE_26"})
    )
    trial = session.trials[0]
    assert (trial.fps, trial.layout) == (60.0, "halpe-26")
    report = step_pose(session, trial, "cam0", tmp_path / "out", RunConfig())
    assert report["fps"] == 60.0 and report["frames"] == 5 and report["layout"] == "halpe-26"
    written = read_keypoints_npz(tmp_path / "out" / "static" / "pose" / "cam0.npz")
    assert written.fps == 60.0 and np.isnan(written.keypoints[0]).any()


def test_trial_fps_covers_an_npz_without_one_and_must_agree(tmp_path: Path) -> None:
    kp = np.c_[np.full((4, 26, 2), 300.0), np.full((4, 26, 1), 0.9)]
    write_keypoints_npz(tmp_path / "a.npz", PoseResult(kp, HALPE_26, "test"))
    write_keypoints_npz(tmp_path / "b.npz", PoseResult(kp, HALPE_26, "test", fps=30.0))
    session = load_session(
        _write(tmp_path, {"keypoints": {"cam0": "a.npz", "cam1": "b.npz"}, "fps": 50})
    )
    trial = session.trials[0]
    assert step_pose(session, trial, "cam0", tmp_path / "out", RunConfig())["fps"] == 50.0
    with pytest.raises(PipelineError, match="cam1's keypoints say 30 fps but session.json says 50"):
        step_pose(session, trial, "cam1", tmp_path / "out", RunConfig())


def test_bad_trial_options_are_listed(tmp_path: Path) -> None:
    for name in ("a.mp4", "b.mp4"):
        (tmp_path / name).write_bytes(b"x")
    _write(tmp_path, {"videos": {"cam0": "a.mp4", "cam1": "b.mp4"}, "fps": 60})
    with pytest.raises(SessionError, match="a video's frame rate is read from the file"):
        load_session(tmp_path)
    for name in ("a.npz", "b.npz"):
        (tmp_path / name).write_bytes(b"x")
    _write(tmp_path, {"keypoints": {"cam0": "a.npz", "cam1": "b.npz"}, "fps": "60", "layout": "x"})
    with pytest.raises(SessionError, match="fps must be a number.*unknown keypoint layout 'x'"):
        load_session(tmp_path)
