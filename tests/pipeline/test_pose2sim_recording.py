"""A recording in Pose2Sim's own formats, end to end with no converted file: its calibration
TOML (4 distortion coefficients, Z up), OpenPose JSON folders named its way with no frame rate,
a 12-frame static trial and hardware-synced cameras. It must give the kinematics the same
recording gives in markerflow's native formats (our calibration JSON, keypoint NPZs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks.pose2sim_run import _body25, _calib_toml
from pipeline.config import RunConfig
from pipeline.io.mot import read_mot
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.synthetic.faults import Faults, write_fault_session


def _pose2sim_project(native: Path, root: Path) -> Path:
    """The native session rewritten as Pose2Sim lays a project out."""
    session = load_session(native)
    (root / "calibration").mkdir(parents=True)
    (root / "calibration" / "Calib.toml").write_text(_calib_toml(session))
    trials = []
    for trial in session.trials:
        folders, fps = {}, None
        for cam in session.camera_names:
            kp, fps = _body25(trial.sources[cam])
            folder = root / "pose" / trial.name / f"{cam}_json"
            folder.mkdir(parents=True)
            for i, frame in enumerate(kp):
                people = [{"person_id": [-1], "pose_keypoints_2d": frame.ravel().tolist()}]
                doc = {"version": 1.3, "people": people if frame[:, 2].any() else []}
                # Pose2Sim's names: trial, camera, then the frame number after a dot
                (folder / f"{trial.name}_{cam}.{i:05d}.json").write_text(json.dumps(doc))
            folders[cam] = str(folder.relative_to(root))
        trials.append({"name": trial.name, "kind": trial.kind, "keypoints": folders, "fps": fps})
    doc = json.loads((native / "session.json").read_text())
    doc.update(calibration="calibration/Calib.toml", trials=trials, sync="none")
    (root / "session.json").write_text(json.dumps(doc))
    return root


@pytest.mark.slow
def test_a_pose2sim_recording_gives_the_native_formats_kinematics(tmp_path: Path) -> None:
    native = write_fault_session(
        tmp_path / "native", Faults(), n_cameras=4, static_frames=12, sync="none"
    )
    project = _pose2sim_project(native, tmp_path / "pose2sim")
    session = load_session(project)
    assert [c.dist.size for c in session.cameras] == [4, 4, 4, 4]
    assert session.static_trial is not None and session.sync == "none"
    ours = process_session(load_session(native), tmp_path / "out-native", RunConfig())
    theirs = process_session(session, tmp_path / "out-pose2sim", RunConfig())
    for name in ("static", "walk"):
        assert theirs[name]["status"] == "done", theirs[name].get("error")
        assert ours[name]["status"] == "done", ours[name].get("error")
    on = theirs["static"]["steps"]["scaling"]["scaled_on"]
    assert on["trial"] == "static" and on["frames"] <= 12
    a = read_mot(tmp_path / "out-native" / "walk" / "kinematics.mot")
    b = read_mot(tmp_path / "out-pose2sim" / "walk" / "kinematics.mot")
    assert a.values.shape == b.values.shape and a.values.shape[0] > 50
    rotations = [i for i, n in enumerate(a.names) if not n.endswith(("_tx", "_ty", "_tz"))]
    assert np.nanmax(np.abs(a.values[:, rotations] - b.values[:, rotations])) < 0.5  # deg
