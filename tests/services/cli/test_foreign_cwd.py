"""`markerflow process` run from a folder holding another project's `models/` and `pipeline/`
packages: every process it starts (the IK pool's fork server included) imports the installed
markerflow, never those folders."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.camera import cameras_to_dict
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import fixed_pair, write_keypoint_upload

pytestmark = pytest.mark.slow

#: Another project's packages import fine: they must simply never be the ones imported.
SHADOW = '"""Another project\'s {name} package."""\nOTHER_PROJECT = True\n'


def _session(root: Path) -> Path:
    cams = fixed_pair()
    trials = []
    for name, kind, motion, seconds in (
        ("static", "static", "static", None),
        ("walk", "dynamic", "walk", 2.0),
    ):
        truth = synthesize_trial(motion, 3, rate_hz=60.0, duration_s=seconds)
        files = {}
        for cam in cams:
            path = root / "kp" / f"{name}_{cam.name}.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            write_keypoint_upload(truth.keypoints_clean, cam, path, f"synthetic {motion}")
            files[cam.name] = str(path.relative_to(root))
        trials.append({"name": name, "kind": kind, "keypoints": files})
    subject = synthesize_trial("static", 3, rate_hz=60.0).subject
    (root / "session.json").write_text(
        json.dumps(
            {
                "format": "markerflow-session",
                "version": 1,
                "subject": {"height_m": subject.height_m, "mass_kg": subject.mass_kg},
                "calibration": cameras_to_dict(cams),
                "sync": "none",
                "trials": trials,
            }
        )
    )
    return root


def test_process_from_a_folder_with_another_projects_packages(tmp_path: Path) -> None:
    elsewhere = tmp_path / "other-project"
    for name in ("models", "pipeline", "services"):
        (elsewhere / name).mkdir(parents=True)
        (elsewhere / name / "__init__.py").write_text(SHADOW.format(name=name))
    (elsewhere / "models" / "registry.py").write_text("def load_registry():\n    return None\n")
    session = _session(tmp_path / "session")
    markerflow = Path(sys.executable).with_name("markerflow")
    done = subprocess.run(
        [str(markerflow), "process", str(session), "--ik-workers", "2"],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert (session / "output" / "walk" / "kinematics.mot").is_file()
