"""A capture session on disk: ``session.json`` with subject, calibration and trials.

Schema (paths are relative to the session directory)::

    {
      "format": "markerflow-session", "version": 1,
      "subject": {"height_m": 1.75, "mass_kg": 70.0, "sex": null},  # height "auto" or absent:
                                                                      # estimated
      "calibration": "calibration.json",  # or .toml, .qca.txt, or inline {"cameras": [...]}
      "sync": "auto",                     # optional: "auto" | "none" | "reprojection"
      "trials": [
        {"name": "static", "kind": "static",
         "videos": {"cam0": "videos/static/cam0.mp4", "cam1": "videos/static/cam1.mp4"}},
        {"name": "walk", "kind": "dynamic",
         "keypoints": {"cam0": "kp/walk_cam0.npz", "cam1": "kp/walk_cam1/"}}
      ]
    }

A trial gives either one video per camera or one 2D-keypoint source per camera (an NPZ
file, or a directory of OpenPose-style JSON). A keypoint trial may add ``"fps"`` (for files
that carry no frame rate) and ``"layout"`` (``body-25b``, say, where the files cannot tell).
At most one trial is ``static``; with none, the model is scaled on the stillest window of
the dynamic trials. ``sync`` says how the cameras are aligned in time
(pipeline.sync.calibrated): ``none`` for hardware-synced cameras.
Validation reports every problem at once.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pipeline.calibration.toml_import import load_calibration
from pipeline.camera import Camera, cameras_from_dict
from pipeline.errors import PipelineError, SessionError, UnknownLayoutError
from pipeline.pose.layouts import get_layout
from pipeline.stage_configs import SYNC_METHODS, SyncConfig, SyncMethod
from pipeline.subject_limits import HEIGHT_RANGE_M, MASS_RANGE_KG

SESSION_FORMAT = "markerflow-session"
TrialKind = Literal["static", "dynamic"]


@dataclass(frozen=True)
class SubjectInfo:
    #: None: estimated from the keypoints (``pipeline.subject_height``).
    height_m: float | None
    mass_kg: float
    sex: str | None = None


@dataclass(frozen=True)
class TrialSpec:
    name: str
    kind: TrialKind
    #: camera name -> absolute path of its video, or of its 2D keypoints (NPZ or JSON dir)
    sources: dict[str, Path]
    source_kind: Literal["videos", "keypoints"]
    #: Keypoint trials: frames per second where the files carry none, and the keypoint
    #: layout where the files cannot tell it (a JSON folder of nobody, say).
    fps: float | None = None
    layout: str | None = None


@dataclass(frozen=True)
class Session:
    root: Path
    subject: SubjectInfo
    cameras: tuple[Camera, ...]
    trials: tuple[TrialSpec, ...]
    #: How the cameras are aligned in time; None: not given (the pipeline's default).
    sync: SyncMethod | None = None

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def sync_method(self, override: SyncMethod | None = None) -> SyncMethod:
        """The sync a run of this session uses: ``override`` (``process --sync``), else
        session.json's, else the pipeline's default."""
        return override or self.sync or SyncConfig().method

    @property
    def static_trial(self) -> TrialSpec | None:
        """The standing-still trial for scaling; None in a session of dynamic trials only."""
        return next((t for t in self.trials if t.kind == "static"), None)

    def trial(self, name: str) -> TrialSpec:
        for t in self.trials:
            if t.name == name:
                return t
        raise KeyError(f"no trial {name!r}; have {', '.join(t.name for t in self.trials)}")


def _subject(raw: Any, problems: list[str]) -> SubjectInfo | None:
    if not isinstance(raw, dict):
        problems.append("'subject' must be an object with height_m and mass_kg")
        return None
    auto = raw.get("height_m", "auto") in ("auto", None)
    try:
        height, mass = None if auto else float(raw["height_m"]), float(raw["mass_kg"])
    except (KeyError, TypeError, ValueError):
        problems.append(
            "subject needs numeric 'mass_kg' (kilograms) and 'height_m' (metres, or \"auto\" "
            "to estimate it from the keypoints)"
        )
        return None
    if height is not None and not HEIGHT_RANGE_M[0] <= height <= HEIGHT_RANGE_M[1]:
        problems.append(f"subject.height_m {height} is outside {HEIGHT_RANGE_M} (metres?)")
    if not MASS_RANGE_KG[0] <= mass <= MASS_RANGE_KG[1]:
        problems.append(f"subject.mass_kg {mass} is outside {MASS_RANGE_KG} (kilograms?)")
    return SubjectInfo(height, mass, raw.get("sex"))


def _cameras(raw: Any, root: Path, problems: list[str]) -> tuple[Camera, ...]:
    try:
        if isinstance(raw, str):
            path = root / raw
            if not path.is_file():
                problems.append(f"calibration file {raw} does not exist")
                return ()
            return tuple(load_calibration(path))
        if isinstance(raw, dict):
            return tuple(cameras_from_dict(raw, source="session.json calibration"))
    except PipelineError as exc:
        problems.append(f"calibration: {exc}")
        return ()
    problems.append("'calibration' must be a file path or an object with 'cameras'")
    return ()


def _trial(raw: Any, i: int, root: Path, cams: tuple[str, ...], problems: list[str]):
    if not isinstance(raw, dict) or not isinstance(raw.get("name"), str):
        problems.append(f"trials[{i}] needs a 'name'")
        return None
    name = raw["name"]
    kind = raw.get("kind")
    if kind not in ("static", "dynamic"):
        problems.append(f"trial {name!r}: kind must be 'static' or 'dynamic', got {kind!r}")
    given = [k for k in ("videos", "keypoints") if k in raw]
    if len(given) != 1 or not isinstance(raw[given[0]], dict):
        problems.append(f"trial {name!r}: give exactly one of 'videos' or 'keypoints' per camera")
        return None
    source_kind = given[0]
    sources: dict[str, Path] = {}
    for cam, rel in raw[source_kind].items():
        path = root / str(rel)
        if cams and cam not in cams:
            problems.append(
                f"trial {name!r}: camera {cam!r} is not in the calibration ({', '.join(cams)})"
            )
        elif not path.exists():
            problems.append(f"trial {name!r}: {source_kind[:-1]} for {cam} not found: {rel}")
        sources[cam] = path
    missing = [c for c in cams if c not in sources]
    if missing:
        problems.append(f"trial {name!r}: no {source_kind[:-1]} for camera(s) {', '.join(missing)}")
    if len(sources) < 2:
        problems.append(f"trial {name!r}: needs at least two cameras, has {len(sources)}")
    fps, layout = _keypoint_options(raw, name, source_kind, problems)
    return TrialSpec(name, kind, sources, source_kind, fps, layout)


def _keypoint_options(
    raw: dict, name: str, source_kind: str, problems: list[str]
) -> tuple[float | None, str | None]:
    """A keypoint trial's optional ``fps`` and ``layout``; videos carry their own frame rate."""
    fps, layout = raw.get("fps"), raw.get("layout")
    if source_kind == "videos" and (fps is not None or layout is not None):
        problems.append(
            f"trial {name!r}: 'fps' and 'layout' apply to keypoint trials; "
            "a video's frame rate is read from the file"
        )
        return None, None
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, int | float) or not 1 <= fps <= 1000:
            problems.append(f"trial {name!r}: fps must be a number of frames per second, 1-1000")
            fps = None
        else:
            fps = float(fps)
    if layout is not None:
        try:
            layout = get_layout(str(layout)).name
        except UnknownLayoutError as exc:
            problems.append(f"trial {name!r}: {exc}")
            layout = None
    return fps, layout


def load_session(session_dir: Path | str) -> Session:
    """Read and validate ``session_dir/session.json``; raises SessionError listing all problems."""
    root = Path(session_dir).resolve()
    path = root / "session.json"
    if not path.is_file():
        raise SessionError(path, ["session.json not found; see docs/formats.md for the layout"])
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise SessionError(path, [f"not valid JSON ({exc})"]) from exc
    problems: list[str] = []
    if not isinstance(doc, dict) or doc.get("format") != SESSION_FORMAT:
        raise SessionError(path, [f"'format' must be {SESSION_FORMAT!r}"])
    subject = _subject(doc.get("subject"), problems)
    cameras = _cameras(doc.get("calibration"), root, problems)
    names = tuple(c.name for c in cameras)
    trials = []
    raw_trials = doc.get("trials")
    if not isinstance(raw_trials, list) or not raw_trials:
        problems.append("'trials' must be a non-empty list")
        raw_trials = []
    for i, raw in enumerate(raw_trials):
        trial = _trial(raw, i, root, names, problems)
        if trial is not None:
            trials.append(trial)
    seen = [t.name for t in trials]
    dupes = sorted({n for n in seen if seen.count(n) > 1})
    if dupes:
        problems.append(f"trial names must be unique: {', '.join(dupes)}")
    sync = doc.get("sync")
    if sync is not None and sync not in SYNC_METHODS:
        problems.append(f"'sync' must be one of {', '.join(SYNC_METHODS)}, got {sync!r}")
    if sum(t.kind == "static" for t in trials) > 1:
        problems.append("more than one static trial; keep one")
    if problems or subject is None:
        raise SessionError(path, problems)
    return Session(root, subject, cameras, tuple(trials), sync)
