"""Several people in imported 2D keypoints: the subject, not the bystander, is processed."""

import json
from pathlib import Path

import numpy as np

from pipeline.camera import save_cameras
from pipeline.config import RunConfig
from pipeline.io.trc import read_trc
from pipeline.pose.layouts import BODY_25
from pipeline.pose.stub import BODY25_INDEX
from pipeline.run.process import process_session
from pipeline.session import load_session
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial


def _body25(cam, points: np.ndarray) -> np.ndarray:
    """(T, 20, 3) world points -> (T, 25, 3) BODY_25 pixels with confidence."""
    uv = cam.project(points.reshape(-1, 3)).reshape(points.shape[0], 20, 2)
    out = np.full((points.shape[0], 25, 3), np.nan)
    out[..., 2] = 0.0
    out[:, list(BODY25_INDEX), :2] = uv
    out[:, list(BODY25_INDEX), 2] = 0.9
    return out


def test_bystander_larger_in_one_camera_is_not_the_subject(tmp_path: Path) -> None:
    rig = virtual_rig(4)
    cams = list(rig.cameras)
    trials = {}
    rng = np.random.default_rng(0)
    for name, motion in (("static", "static"), ("squat", "squat")):
        subject = synthesize_trial(motion, 31, duration_s=2.0).keypoints_clean
        other = synthesize_trial("arm_raise", 32, duration_s=2.0).keypoints_clean
        # The bystander stands nearer cam1 and farther from cam0: the largest person in
        # cam1's image (617 vs 365 px tall), smaller than the subject in cam0's (368 vs 410).
        centre = subject.positions[0].mean(axis=0)
        toward, away = cams[1].centre_m - centre, cams[0].centre_m - centre
        toward[1] = away[1] = 0.0
        shift = 0.3 * toward - 0.25 * away
        people = np.stack([subject.positions, other.positions + shift], axis=1)  # (T, 2, 20, 3)
        sources = {}
        for cam in cams:
            pix = np.stack([_body25(cam, people[:, p]) for p in range(2)], axis=1)
            order = rng.permuted(np.tile([0, 1], (pix.shape[0], 1)), axis=1)
            pix = np.take_along_axis(pix, order[:, :, None, None], axis=1)
            path = tmp_path / f"{name}_{cam.name}.npz"
            np.savez(path, keypoints=pix, layout=np.str_(BODY_25.name), fps=np.float64(60.0))
            sources[cam.name] = path.name
        trials[name] = (sources, subject)
    save_cameras(tmp_path / "calibration.json", cams)
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": 1.75, "mass_kg": 70.0},
        "calibration": "calibration.json",
        "trials": [
            {"name": n, "kind": "static" if n == "static" else "dynamic", "keypoints": src}
            for n, (src, _) in trials.items()
        ],
    }
    (tmp_path / "session.json").write_text(json.dumps(doc))
    reports = process_session(load_session(tmp_path), tmp_path / "out", RunConfig())
    assert reports["squat"]["status"] == "done", reports["squat"].get("error")
    est = read_trc(tmp_path / "out" / "squat" / "keypoints.trc").positions
    truth = trials["squat"][1].positions[: est.shape[0]]
    err = np.linalg.norm(est - truth, axis=2)
    assert np.nanmedian(err) < 0.01  # the subject's keypoints, to the millimetre
    assert (tmp_path / "out" / "squat" / "kinematics.mot").is_file()
