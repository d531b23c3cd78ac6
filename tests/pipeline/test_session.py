import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import Camera, save_cameras
from pipeline.errors import SessionError
from pipeline.session import load_session
from pipeline.stage_configs import SyncConfig


def _camera(name: str) -> Camera:
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return Camera(name, K, np.zeros(5), (1280, 720), np.eye(3), np.array([0.0, 0.0, 3.0]))


def _session(
    tmp_path: Path, trials: list[dict], subject: dict | None = None, **extra: object
) -> Path:
    save_cameras(tmp_path / "calibration.json", [_camera("cam0"), _camera("cam1")])
    for t in trials:
        for rel in t.get("videos", {}).values():
            (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / rel).write_bytes(b"x")
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": subject or {"height_m": 1.7, "mass_kg": 65.0},
        "calibration": "calibration.json",
        "trials": trials,
        **extra,
    }
    (tmp_path / "session.json").write_text(json.dumps(doc))
    return tmp_path


def test_valid_session(tmp_path: Path) -> None:
    root = _session(
        tmp_path,
        [
            {
                "name": "static",
                "kind": "static",
                "videos": {"cam0": "v/s0.mp4", "cam1": "v/s1.mp4"},
            },
            {"name": "walk", "kind": "dynamic", "videos": {"cam0": "v/w0.mp4", "cam1": "v/w1.mp4"}},
        ],
    )
    s = load_session(root)
    assert s.camera_names == ("cam0", "cam1")
    assert s.static_trial.name == "static"
    assert s.trial("walk").sources["cam1"] == root.resolve() / "v/w1.mp4"


def test_every_problem_is_named_at_once(tmp_path: Path) -> None:
    root = _session(
        tmp_path,
        [
            {"name": "walk", "kind": "dynamic", "videos": {"cam0": "v/w0.mp4"}},
            {"name": "run", "kind": "sprint", "videos": {"cam0": "v/r0.mp4", "cam9": "v/r9.mp4"}},
        ],
        subject={"height_m": 175, "mass_kg": 70},
    )
    (root / "v" / "r9.mp4").unlink()
    with pytest.raises(SessionError) as info:
        load_session(root)
    problems = " | ".join(info.value.problems)
    assert "height_m 175" in problems
    assert "no video for camera(s) cam1" in problems
    assert "needs at least two cameras" in problems
    assert "kind must be 'static' or 'dynamic'" in problems
    assert "camera 'cam9' is not in the calibration" in problems
    assert len(info.value.problems) >= 5


def test_missing_files(tmp_path: Path) -> None:
    root = _session(
        tmp_path,
        [
            {
                "name": "static",
                "kind": "static",
                "videos": {"cam0": "v/s0.mp4", "cam1": "v/s1.mp4"},
            },
        ],
    )
    (root / "v" / "s1.mp4").unlink()
    with pytest.raises(SessionError, match="video for cam1 not found: v/s1.mp4"):
        load_session(root)
    (root / "calibration.json").unlink()
    with pytest.raises(SessionError, match="calibration file calibration.json does not exist"):
        load_session(root)


def test_not_a_session(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="session.json not found"):
        load_session(tmp_path)
    (tmp_path / "session.json").write_text("{nope")
    with pytest.raises(SessionError, match="not valid JSON"):
        load_session(tmp_path)


WALK = {"name": "walk", "kind": "dynamic", "videos": {"cam0": "v/w0.mp4", "cam1": "v/w1.mp4"}}


def test_no_static_trial_is_accepted_and_sync_is_read(tmp_path: Path) -> None:
    s = load_session(_session(tmp_path, [WALK], sync="none"))
    assert s.static_trial is None and s.sync == "none"
    assert load_session(_session(tmp_path, [WALK])).sync is None  # not given: the default
    # What a run uses: process --sync first, then session.json's, then the pipeline's default
    assert (s.sync_method(), s.sync_method("reprojection")) == ("none", "reprojection")
    assert load_session(_session(tmp_path, [WALK])).sync_method() == SyncConfig().method


def test_unknown_sync_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SessionError, match="'sync' must be one of auto, none, reprojection"):
        load_session(_session(tmp_path, [WALK], sync="hardware"))
