"""A session whose height is "auto", with dynamic trials only (Pose2Sim's demo)."""

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import Camera, save_cameras
from pipeline.errors import SessionError
from pipeline.session import load_session


def _write(root: Path, subject: dict, kinds: list[str]) -> Path:
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    cams = [Camera(n, K, np.zeros(5), (1280, 720), np.eye(3), [0, 0, 3.0]) for n in ("a", "b")]
    save_cameras(root / "calibration.json", cams)
    for n in ("a", "b"):
        (root / f"{n}.mp4").write_bytes(b"x")
    trials = [
        {"name": f"t{i}", "kind": kind, "videos": {"a": "a.mp4", "b": "b.mp4"}}
        for i, kind in enumerate(kinds)
    ]
    doc = {"format": "markerflow-session", "version": 1, "subject": subject, "trials": trials}
    (root / "session.json").write_text(json.dumps({**doc, "calibration": "calibration.json"}))
    return root


@pytest.mark.parametrize("subject", [{"mass_kg": 70.0}, {"height_m": "auto", "mass_kg": 70}])
def test_auto_height_and_no_static_trial(tmp_path: Path, subject: dict) -> None:
    session = load_session(_write(tmp_path, subject, ["dynamic", "dynamic"]))
    assert session.subject.height_m is None and session.subject.mass_kg == 70.0
    assert session.static_trial is None


def test_subject_problems(tmp_path: Path) -> None:
    _write(tmp_path, {"height_m": "tall", "mass_kg": 70}, ["static", "static"])
    with pytest.raises(SessionError, match='"auto".*more than one static trial') as info:
        load_session(tmp_path)
    assert len(info.value.problems) == 2
