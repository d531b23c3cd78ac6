"""Pose2Sim 0.10.49 on a markerflow session's 2D keypoints, for `bench speed` to time.

``prepare_project`` writes a Pose2Sim project for the session's dynamic trial: its demo
``Config.toml`` (from the wheel the venv installed) with the subject, frame rate and BODY_25
set and every plot and display off; ``calibration/Calib.toml`` from our cameras; and
``pose/<camera>_json/`` OpenPose JSON files of the same keypoints markerflow reads (markerflow
20-keypoint layouts are written as BODY_25 with the missing points at zero confidence).
``run_pose2sim`` runs, in that venv, person association, triangulation, filtering, marker
augmentation and kinematics (the post-pose stages; the demo's cameras are hardware-synced, so
its synchronization is not run) and returns each stage's seconds and their total.

Pose2Sim's world is Z up and ours Y up: a world point p (ours) is (p_z, p_x, p_y) in
Pose2Sim's, so its rotations are ``R @ A.T`` with A that permutation, and it writes the same
Y-up TRC back (pose2sim.common.zup2yup).
"""

from __future__ import annotations

import json
import re
import subprocess
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from pipeline.io.mot import read_mot
from pipeline.pose.keypoint_files import read_keypoints_npz, read_openpose_json
from pipeline.session import Session, SubjectInfo

#: Ours (Y up) -> Pose2Sim's (Z up): (x, y, z) -> (z, x, y).
_A = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

_STAGES = ("personAssociation", "triangulation", "filtering", "markerAugmentation", "kinematics")

_RUNNER = """
import json, os, sys, time, logging
os.environ.setdefault("MPLBACKEND", "Agg")
from Pose2Sim import Pose2Sim
out = {}
for stage in %r:
    t0 = time.perf_counter()
    getattr(Pose2Sim, stage)()
    out[stage] = time.perf_counter() - t0
print("SECONDS " + json.dumps(out))
"""


def _config_text(python: Path, subject: SubjectInfo, fps: float) -> str:
    code = (
        "import importlib.resources as r, Pose2Sim; "
        "print((r.files('Pose2Sim') / 'Demo_SinglePerson' / 'Config.toml').read_text())"
    )
    text = subprocess.run([str(python), "-c", code], check=True, capture_output=True, text=True)
    return _edit_config(text.stdout, subject, fps)


def _edit_config(text: str, subject: SubjectInfo, fps: float) -> str:
    def setting(key: str, value: str) -> None:
        nonlocal text
        text, n = re.subn(rf"(?m)^(\s*{key}\s*=\s*)[^#\n]*", rf"\g<1>{value} ", text, count=1)
        if n == 0:
            raise ValueError(f"Pose2Sim's Config.toml has no {key!r}")

    # An unknown height stays 'auto': Pose2Sim then estimates it from the keypoints, as we do.
    height = "'auto'" if subject.height_m is None else f"{subject.height_m:.3f}"
    setting("participant_height", height)
    setting("participant_mass", f"{subject.mass_kg:.3f}")  # an input of its marker augmenter
    setting("frame_rate", f"{fps:g}")
    setting("frame_range", "'all'")
    setting("pose_model", "'BODY_25'")
    for flag in ("display_figures", "save_filt_plots", "show_interp_indices"):
        setting(flag, "false")
    return text


def _calib_toml(session: Session) -> str:
    lines = []
    for cam in session.cameras:
        rvec, _ = cv2.Rodrigues(np.asarray(cam.R) @ _A.T)
        dist = list(np.asarray(cam.dist, dtype=float).ravel()[:4]) + [0.0] * 4
        K = np.asarray(cam.K, dtype=float)
        lines += [
            f"[{cam.name}]",
            f'name = "{cam.name}"',
            f"size = [{float(cam.image_size[0])}, {float(cam.image_size[1])}]",
            "matrix = [" + ", ".join("[" + ", ".join(map(repr, r)) + "]" for r in K.tolist()) + "]",
            "distortions = [" + ", ".join(repr(float(d)) for d in dist[:4]) + "]",
            "rotation = [" + ", ".join(repr(float(v)) for v in rvec.ravel()) + "]",
            "translation = [" + ", ".join(repr(float(v)) for v in np.ravel(cam.t)) + "]",
            "fisheye = false",
            "",
        ]
    lines += ["[metadata]", "adjusted = false", "error = 0.0", ""]
    return "\n".join(lines)


def _body25(path: Path) -> tuple[np.ndarray, float]:
    """``(T, 25, 3)`` BODY_25 keypoints (x, y, confidence) of one camera's source."""
    res = read_openpose_json(path) if path.is_dir() else read_keypoints_npz(path)
    kp = np.asarray(res.keypoints, dtype=float)
    if res.layout.name == "body-25":
        out = kp
    else:  # markerflow's 20 keypoints are BODY_25's minus the eyes and ears
        from pipeline.markers import KEYPOINTS
        from pipeline.pose.layouts import get_layout

        body25 = get_layout("body-25")
        mf = res.to_markerflow()
        out = np.zeros((kp.shape[0], 25, 3))
        for i, name in enumerate(KEYPOINTS):
            if name in body25.names:
                out[:, body25.names.index(name)] = mf[:, i]
    out = np.where(np.isfinite(out), out, 0.0)
    return out, float(res.fps or 60.0)


def prepare_project(session: Session, root: Path, python: Path) -> Path:
    """A Pose2Sim project of the session's first dynamic trial under ``root``."""
    trial = next(t for t in session.trials if t.kind == "dynamic")
    (root / "calibration").mkdir(parents=True, exist_ok=True)
    (root / "calibration" / "Calib.toml").write_text(_calib_toml(session))
    fps = 60.0
    for cam in session.cameras:
        kp, fps = _body25(trial.sources[cam.name])
        folder = root / "pose" / f"{cam.name}_json"
        folder.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(kp):
            person = {"person_id": [-1], "pose_keypoints_2d": frame.ravel().tolist()}
            doc = {"version": 1.3, "people": [person] if frame[:, 2].any() else []}
            (folder / f"{cam.name}_{i:012d}_keypoints.json").write_text(json.dumps(doc))
    (root / "Config.toml").write_text(_config_text(python, session.subject, fps))
    return root


def run_pose2sim(python: Path, project: Path, timeout_s: float = 1800.0) -> dict[str, Any]:
    """Each post-pose stage's seconds, their ``total``, and ``wall_s``: the fresh process's
    whole run (start-up and imports included, as a user runs it); raises with Pose2Sim's
    output on failure."""
    for stale in ("pose-associated", "pose-3d", "kinematics"):
        path = project / stale
        if path.is_dir():
            for f in sorted(path.rglob("*"), reverse=True):
                f.unlink() if f.is_file() else f.rmdir()
    start = time.perf_counter()
    proc = subprocess.run(
        [str(python), "-c", _RUNNER % (_STAGES,)],
        cwd=project,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    wall = time.perf_counter() - start
    marks = [line for line in proc.stdout.splitlines() if line.startswith("SECONDS ")]
    if proc.returncode != 0 or not marks:
        tail = (proc.stdout + proc.stderr)[-3000:]
        raise RuntimeError(f"Pose2Sim failed (exit {proc.returncode}):\n{tail}")
    seconds = json.loads(marks[-1].removeprefix("SECONDS "))
    return {**seconds, "total": sum(seconds.values()), "wall_s": wall}


def kinematics_mot(project: Path) -> Path:
    """The joint angles Pose2Sim wrote: IK on its augmented (``_LSTM``) markers."""
    mots = sorted((project / "kinematics").glob("*_LSTM.mot"))
    if len(mots) != 1:
        found = sorted(p.name for p in (project / "kinematics").glob("*.mot"))
        raise RuntimeError(f"expected one *_LSTM.mot in {project / 'kinematics'}, found {found}")
    return mots[0]


def kinematics_on_frames(project: Path, fps: float, dofs: tuple[str, ...]):
    """Pose2Sim's DOFs ``(T, len(dofs))`` and each row's frame: its TRC's time is the frame's
    index in the JSON folders (from 0) over the frame rate, so ``round(t * fps)``."""
    mot = read_mot(kinematics_mot(project))
    frames = np.round(mot.times * fps).astype(int)
    return frames, np.stack([mot.column(d) for d in dofs], axis=1)
