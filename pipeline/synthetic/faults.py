"""A synthetic 2D-keypoint session with the faults of real recordings, for tests and
`bench consistency`: a camera whose calibration is a few degrees off, a detector bias, and
stretches of left/right swaps in one view. The cameras are hardware-synced (offset 0).

Written as a session directory: ``calibration.json`` (the cameras as calibrated, not as they
were), ``kp/<trial>_<camera>.npz`` (BODY_25, markerflow's keypoint NPZ), ``session.json``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.camera import Camera, save_cameras
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import BODY_25
from pipeline.pose.result import PoseResult
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.subjects import make_subject
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import keypoints_2d


@dataclass(frozen=True)
class Faults:
    """``pan_deg``: camera -> how far the real camera is panned from its calibration;
    ``bias_px``: camera -> (dx, dy) added to every detection; ``swaps``: camera -> frame
    ranges ``(start, stop)`` whose left and right labels are exchanged."""

    pan_deg: Mapping[str, float] = field(default_factory=dict)
    bias_px: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    swaps: Mapping[str, tuple[tuple[int, int], ...]] = field(default_factory=dict)


def panned(camera: Camera, degrees: float) -> Camera:
    """``camera`` turned by ``degrees`` about its own vertical axis and centre."""
    turn = Rotation.from_euler("y", degrees, degrees=True).as_matrix()
    return camera.with_extrinsics(turn @ camera.R, turn @ camera.t)


def write_fault_session(
    root: Path,
    faults: Faults,
    seed: int = 7,
    n_cameras: int = 4,
    motions: tuple[str, ...] = ("walk",),
    duration_s: float = 2.0,
    static_frames: int | None = None,
    noise_px: float = 2.0,
    sync: str = "auto",
) -> Path:
    """Write the session (module docstring); ``static_frames``: add a static trial that
    long. Returns ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    calibrated = list(virtual_rig(seed, n_cameras).cameras)
    real = [
        panned(c, faults.pan_deg[c.name]) if c.name in faults.pan_deg else c for c in calibrated
    ]
    save_cameras(root / "calibration.json", calibrated)
    rng = np.random.default_rng(seed)
    mirror = BODY_25.flip_indices()
    plan = [(m, "dynamic", None) for m in motions]
    if static_frames is not None:
        plan.insert(0, ("static", "static", static_frames))
    trials = []
    for motion, kind, frames in plan:
        traj = synthesize_trial(motion, seed, duration_s=duration_s).keypoints_clean
        if frames is not None:
            traj = traj.frames(0, frames)
        sources = {}
        for cam in real:
            pose = keypoints_2d(traj, cam, "synthetic-faults")
            kp = pose.keypoints.copy()
            seen = kp[..., 2] > 0
            kp[..., :2] += np.where(seen[..., None], rng.normal(0, noise_px, kp[..., :2].shape), 0)
            kp[..., :2] += np.asarray(faults.bias_px.get(cam.name, (0.0, 0.0)))
            for a, b in faults.swaps.get(cam.name, ()) if kind == "dynamic" else ():
                kp[a:b] = kp[a:b][:, mirror]
            rel = f"kp/{motion}_{cam.name}.npz"
            (root / "kp").mkdir(exist_ok=True)
            write_keypoints_npz(root / rel, PoseResult(kp, BODY_25, pose.source, pose.fps))
            sources[cam.name] = rel
        trials.append({"name": motion, "kind": kind, "keypoints": sources})
    subject = make_subject(seed)
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": subject.height_m, "mass_kg": subject.mass_kg, "sex": None},
        "calibration": "calibration.json",
        "sync": sync,
        "trials": trials,
    }
    (root / "session.json").write_text(json.dumps(doc, indent=2))
    return root
