"""The enhancement step estimates a height the session does not give, once per output."""

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import Camera
from pipeline.config import RunConfig
from pipeline.io.trc import write_trc
from pipeline.outputs import height_path
from pipeline.run.process import step_enhancement
from pipeline.session import Session, SubjectInfo, TrialSpec
from pipeline.synthetic.trials import synthesize_trial


def test_auto_height_is_estimated_once_and_reported(tmp_path: Path) -> None:
    truth = synthesize_trial("walk", 2, noise_mm=10.0, duration_s=2.0)
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    cam = Camera("a", K, np.zeros(5), (1280, 720), np.eye(3), [0, 0, 3.0])
    trials = tuple(TrialSpec(n, "dynamic", {}, "keypoints") for n in ("walk", "again"))
    session = Session(tmp_path, SubjectInfo(None, truth.subject.mass_kg), (cam,), trials)
    out = tmp_path / "out"
    write_trc(out / "walk" / "keypoints.trc", truth.keypoints)
    report = step_enhancement(session, trials[0], out, RunConfig())
    height = report["subject_height"]
    assert height["source"] == "estimated" and height["trial"] == "walk"
    assert height["height_m"] == pytest.approx(truth.subject.height_m, rel=0.02)
    assert json.loads(height_path(out).read_text())["height_m"] == height["height_m"]
    # A later trial, even one whose keypoints would say otherwise, uses the same height.
    squat = synthesize_trial("squat", 1, duration_s=1.0)
    write_trc(out / "again" / "keypoints.trc", squat.keypoints)
    again = step_enhancement(session, trials[1], out, RunConfig())["subject_height"]
    assert again == height
