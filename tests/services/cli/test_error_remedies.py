"""Errors a user can cause name the fix: the field, the file, the flag or the command.

Each row of :data:`ERRORS` makes one documented mistake through the `markerflow` command and
checks that what it prints names the remedy. The errors covered:

- missing fps: a keypoint trial whose files carry no frame rate (names ``"fps": 60`` in
  session.json)
- no session.json: a session folder without one
- missing calibration file: session.json names a calibration file that is not there
- mass out of range: ``subject.mass_kg`` in grams
- invalid sync: ``sync`` in session.json not one of its methods
- two static trials: more than one trial of kind ``static``
- unknown camera: ``--cameras`` names a camera the calibration lacks
- bad cutoff: ``--cutoff-hz 0``
- unknown enhancer: ``--model`` names no registered enhancer
- height in cm: ``--height 170``
- kinematics without a trial: neither ``--trial`` nor an argument
- kinematics unknown marker set: ``--markerset`` not one of the marker sets
- kinematics missing trial: ``--trial`` names a file that is not there
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.camera import Camera, save_cameras
from pipeline.io.trc import write_trc
from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import HALPE_26
from pipeline.pose.result import PoseResult
from pipeline.trajectories import MarkerTrajectories
from services.cli.main import app


def _camera(name: str, x: float) -> Camera:
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    return Camera(name, K, np.zeros(4), (1280, 720), np.eye(3), np.array([x, 0.0, 3.0]))


def _session(root: Path, **changes: Any) -> list[str]:
    """A two-camera keypoint session (NPZs without a frame rate), with ``changes`` made to
    its session.json; returns `markerflow process ROOT -o ROOT/out`."""
    kp = np.c_[np.full((4, 26, 2), 300.0), np.full((4, 26, 1), 0.9)]
    for cam in ("cam0", "cam1"):
        write_keypoints_npz(root / f"{cam}.npz", PoseResult(kp, HALPE_26, "test"))
    save_cameras(root / "calibration.json", [_camera("cam0", 0.0), _camera("cam1", 0.5)])
    trial = {
        "name": "walk",
        "kind": "dynamic",
        "keypoints": {"cam0": "cam0.npz", "cam1": "cam1.npz"},
    }
    doc: dict[str, Any] = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": 1.7, "mass_kg": 70.0},
        "calibration": "calibration.json",
        "trials": [trial],
    }
    doc.update(changes)
    (root / "session.json").write_text(json.dumps(doc))
    return ["process", str(root), "-o", str(root / "out")]


def _keypoints_trc(root: Path) -> Path:
    pos = np.random.default_rng(0).uniform(0.0, 1.0, (10, len(KEYPOINTS), 3))
    return write_trc(root / "keypoints.trc", MarkerTrajectories.from_array(KEYPOINTS, pos, 30.0))


def _static_trials(root: Path) -> list[str]:
    args = _session(root)
    doc = json.loads((root / "session.json").read_text())
    trial = doc["trials"][0]
    doc["trials"] = [{**trial, "name": n, "kind": "static"} for n in ("s1", "s2")]
    (root / "session.json").write_text(json.dumps(doc))
    return args


def _enhance(root: Path, *extra: str) -> list[str]:
    trc = str(_keypoints_trc(root))
    return ["enhance", trc, "--height", "1.7", "--mass", "70", "-o", str(root / "m.trc"), *extra]


def _kinematics(root: Path, *files: str) -> list[str]:
    return ["kinematics", *files, "--height", "1.7", "--mass", "70", "-o", str(root / "k")]


@dataclass(frozen=True)
class UserError:
    name: str
    args: Callable[[Path], list[str]]  # builds the inputs under a folder, returns the argv
    remedy: tuple[str, ...]  # what the message must name, each
    exit_code: int = 1


ERRORS = (
    UserError("missing fps", _session, ('"fps": 60', "session.json", "trial 'walk'")),
    UserError("no session.json", lambda root: ["process", str(root)], ("session.json",)),
    UserError(
        "missing calibration file",
        lambda root: _session(root, calibration="missing.json"),
        ("calibration file missing.json does not exist",),
    ),
    UserError(
        "mass out of range",
        lambda root: _session(root, subject={"height_m": 1.7, "mass_kg": 70000}),
        ("subject.mass_kg 70000", "kilograms"),
    ),
    UserError(
        "invalid sync",
        lambda root: _session(root, sync="maybe"),
        ("'sync' must be one of auto, none, reprojection",),
    ),
    UserError("two static trials", _static_trials, ("more than one static trial; keep one",)),
    UserError(
        "unknown camera",
        lambda root: [*_session(root), "--cameras", "cam0,cam9"],
        ("unknown camera(s) ['cam9']", "cameras are ['cam0', 'cam1']"),
    ),
    UserError(
        "bad cutoff",
        lambda root: [*_session(root), "--cutoff-hz", "0"],
        ("filter.cutoff_hz", "must be > 0"),
    ),
    UserError(
        "unknown enhancer",
        lambda root: _enhance(root, "--model", "nosuch"),
        ("'nosuch'", "known: opencap-v0.3"),
    ),
    UserError(
        "height in cm",
        lambda root: [*_enhance(root), "--height", "170"],
        ("height 170", "in metres (e.g. 1.75)"),
    ),
    UserError(
        "kinematics without a trial",
        lambda root: _kinematics(root),
        ("--trial TRIAL.trc",),
        exit_code=2,
    ),
    UserError(
        "kinematics unknown marker set",
        lambda root: [*_kinematics(root, "--trial", str(_keypoints_trc(root))), "--markerset", "x"],
        ("--markerset", "use one of lstm, body25"),
        exit_code=2,
    ),
    UserError(
        "kinematics missing trial",
        lambda root: _kinematics(root, "--trial", str(root / "missing.trc")),
        ("missing.trc",),
    ),
)


def _text(output: str) -> str:
    """The output as one line: rich's boxes and wrapping undone."""
    return " ".join(output.replace("│", " ").split())


@pytest.mark.parametrize("error", ERRORS, ids=[e.name for e in ERRORS])
def test_the_message_names_the_fix(error: UserError, tmp_path: Path) -> None:
    result = CliRunner().invoke(app, error.args(tmp_path))
    text = _text(result.output)
    assert result.exit_code == error.exit_code, text
    for part in error.remedy:
        assert part in text, f"{error.name}: {part!r} not in {text!r}"
    assert "Traceback" not in text


def test_the_docstring_lists_every_error() -> None:
    listed = [line[2:].split(":")[0] for line in __doc__.splitlines() if line.startswith("- ")]
    assert listed == [e.name for e in ERRORS]
    assert len(ERRORS) >= 8
