"""A complete synthetic capture session on disk: calibration, videos, session.json, truth.

Layout of a session directory (all paths in session.json relative to it, ``/``-separated)::

    session.json                  the session document (schema below)
    calibration.json              markerflow calibration JSON (pipeline.camera)
    videos/<trial>/<camera>.mp4   rendered disks (pipeline.synthetic.render), mp4v, 60 fps
    truth/<trial>/                keypoints.trc, markers.trc, truth.mot, subject.json
                                  (pipeline.synthetic.trials.write_trial) and offsets.json

session.json, format ``markerflow-session`` version 1 (readers ignore unknown keys)::

    {"format": "markerflow-session", "version": 1,
     "subject": {"height_m": 1.75, "mass_kg": 70.2, "sex": null},  # sex: "female"|"male"|null
     "calibration": "calibration.json",      # a path, or inline {"cameras": [...]} as in
                                             # pipeline.camera's calibration JSON
     "trials": [
        {"name": "static", "kind": "static",              # kind: "static" | "dynamic"
         "videos": {"cam0": "videos/static/cam0.mp4", "cam1": "videos/static/cam1.mp4"}},
        {"name": "walk", "kind": "dynamic",
         "keypoints": {"cam0": "pose/walk/cam0.npz",      # or, instead of videos: 2D
                       "cam1": "pose/walk/openpose_cam1/"}}  # keypoints, an NPZ or an
     ],                                                     # OpenPose JSON folder per camera
     "synthetic": {...}}                     # optional provenance (written here, never read)

Trial names are unique; each trial has exactly one of ``videos`` / ``keypoints``, a non-empty
object from camera name to path. The static trial (kind ``static``) is for scaling.

offsets.json (truth, not part of the schema): ``{"convention": ..., "fps": 60.0,
"offsets_frames": {"cam0": 0, "cam1": 4}, "n_frames": {"cam0": 181, "cam1": 185},
"truth_frames": 181}``; camera ``c``'s frame ``i`` shows truth frame ``i - offset``
(pipeline.sync.velocity's sign convention, see pipeline.synthetic.render).

Every trial of a session has the subject of the seed (pipeline.synthetic.subjects) and the
cameras of the seed's rig (pipeline.synthetic.rig); each trial gets its own offsets
(rig.trial_offsets). The videos show ``trial.keypoints``, i.e. with ``noise_mm`` of noise when
it is non-zero.
session.json is written last, so a directory without one is an unfinished session.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

from pipeline.camera import save_cameras
from pipeline.errors import SessionFormatError
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import read_mot
from pipeline.io.trc import read_trc
from pipeline.synthetic.motions import MOTIONS
from pipeline.synthetic.render import RENDERER_VERSION, RenderConfig, render_rig
from pipeline.synthetic.rig import RIG_VERSION, RigSpec, trial_offsets, virtual_rig
from pipeline.synthetic.subjects import make_subject
from pipeline.synthetic.trials import GENERATOR_VERSION, synthesize_trial, write_trial
from pipeline.trajectories import Coordinates

SESSION_FORMAT: Final[str] = "markerflow-session"
SESSION_VERSION: Final[int] = 1
TRIAL_KINDS: Final[tuple[str, ...]] = ("static", "dynamic")
SEXES: Final[tuple[str, ...]] = ("female", "male")
OFFSET_CONVENTION: Final[str] = (
    "camera c's frame i shows the instant of camera 0's frame i - offset (truth frame "
    "i - offset); positive: camera c started recording earlier"
)


@dataclass(frozen=True)
class SessionConfig:
    """What :func:`write_session` makes. ``duration_s`` None: each motion's default."""

    motions: tuple[str, ...] = ("static", "walk", "squat")
    seed: int = 0
    resolution: tuple[int, int] = (1280, 720)
    noise_mm: float = 0.0
    duration_s: float | None = None
    fps: float = 60.0
    n_cameras: int = 2
    render: RenderConfig = RenderConfig()

    def __post_init__(self) -> None:
        if not self.motions:
            raise SessionFormatError("a session needs at least one motion")
        unknown = [m for m in self.motions if m not in MOTIONS]
        if unknown:
            raise SessionFormatError(
                f"unknown motion(s) {', '.join(unknown)}; choose from {', '.join(MOTIONS)}"
            )
        dupes = sorted({m for m in self.motions if self.motions.count(m) > 1})
        if dupes:
            raise SessionFormatError(f"motion(s) {', '.join(dupes)} listed twice")


@dataclass(frozen=True)
class SyntheticSession:
    root: Path
    document: dict[str, Any]
    rig: RigSpec
    offsets_frames: dict[str, tuple[int, ...]]  # per trial, cam0 first


def trial_kind(motion: str) -> str:
    return "static" if motion == "static" else "dynamic"


def write_session(
    out_dir: Path | str,
    config: SessionConfig | None = None,
    on_video: Callable[[str, str], None] | None = None,
) -> SyntheticSession:
    """Write the whole session directory (module docstring) for ``config``; ``on_video(trial,
    camera)`` is called after each video is written."""
    cfg = config or SessionConfig()
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    rig = virtual_rig(cfg.seed, cfg.n_cameras, cfg.resolution, cfg.fps)
    save_cameras(root / "calibration.json", rig.cameras)
    entries, offsets = [], {}
    for motion in cfg.motions:
        entry, offsets[motion] = _write_trial(root, motion, rig, cfg, on_video)
        entries.append(entry)
    subject = make_subject(cfg.seed)  # the subject of every trial of the seed
    doc = {
        "format": SESSION_FORMAT,
        "version": SESSION_VERSION,
        "subject": {"height_m": subject.height_m, "mass_kg": subject.mass_kg, "sex": None},
        "calibration": "calibration.json",
        "trials": entries,
        "synthetic": {
            "seed": cfg.seed,
            "noise_mm": cfg.noise_mm,
            "generator": GENERATOR_VERSION,
            "rig": RIG_VERSION,
            "renderer": RENDERER_VERSION,
            "truth": "truth",
        },
    }
    validate_session(doc, str(root / "session.json"), root)
    _write_json(root / "session.json", doc)
    return SyntheticSession(root, doc, rig, offsets)


def _write_trial(
    root: Path,
    motion: str,
    rig: RigSpec,
    cfg: SessionConfig,
    on_video: Callable[[str, str], None] | None,
) -> tuple[dict[str, Any], tuple[int, ...]]:
    """Truth and videos of one motion -> its session.json entry and its offsets."""
    trial = synthesize_trial(motion, cfg.seed, cfg.noise_mm, cfg.fps, cfg.duration_s)
    truth = root / "truth" / motion
    write_trial(trial, truth)
    trial_rig = replace(rig, offsets_frames=trial_offsets(cfg.seed, motion, cfg.n_cameras))
    videos = render_rig(
        root / "videos" / motion,
        trial_rig,
        trial.keypoints,
        cfg.seed,
        cfg.render,
        None if on_video is None else lambda camera: on_video(motion, camera),
    )
    _write_json(
        truth / "offsets.json",
        {
            "convention": OFFSET_CONVENTION,
            "fps": rig.fps,
            "offsets_frames": trial_rig.offsets_by_name(),
            "n_frames": {name: v.n_frames for name, v in videos.items()},
            "truth_frames": trial.keypoints.n_frames,
        },
    )
    entry = {
        "name": motion,
        "kind": trial_kind(motion),
        "videos": {name: v.path.relative_to(root).as_posix() for name, v in videos.items()},
    }
    return entry, trial_rig.offsets_frames


def truth_kinematics(truth_dir: Path, first_frame: int) -> Coordinates:
    """A trial's true joint angles (``truth_dir/truth.mot``) on the time axis of an output
    whose frame 0 is camera 0's frame ``first_frame`` (the report's ``first_frame["cam0"]``):
    camera 0's frame ``i`` shows truth frame ``i``."""
    rate_hz = read_trc(truth_dir / "keypoints.trc").rate_hz
    truth = read_mot(truth_dir / "truth.mot")
    return Coordinates(truth.names, truth.values, truth.times - first_frame / rate_hz)


def _write_json(path: Path, doc: Mapping[str, Any]) -> None:
    write_json_atomic(path, doc)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _paths(value: Any, where: str, source: str) -> None:
    if not isinstance(value, Mapping) or not value:
        raise SessionFormatError(f"{source}: {where} must be a non-empty object camera -> path")
    for cam, path in value.items():
        if not (isinstance(cam, str) and cam and isinstance(path, str) and path):
            raise SessionFormatError(f"{source}: {where}: camera {cam!r} needs a path string")


def validate_session(
    doc: Any, source: str = "session.json", session_dir: Path | None = None
) -> None:
    """Raise :class:`SessionFormatError` naming the field unless ``doc`` follows the schema
    (module docstring); with ``session_dir``, also every referenced file must exist."""
    if not isinstance(doc, Mapping) or doc.get("format") != SESSION_FORMAT:
        raise SessionFormatError(
            f"{source}: not a markerflow session (format != {SESSION_FORMAT!r})"
        )
    if doc.get("version") != SESSION_VERSION:
        raise SessionFormatError(
            f"{source}: session version {doc.get('version')!r} is not supported "
            f"(this markerflow reads version {SESSION_VERSION})"
        )
    subject = doc.get("subject")
    if not isinstance(subject, Mapping):
        raise SessionFormatError(f"{source}: 'subject' must be an object")
    for field in ("height_m", "mass_kg"):
        if not (_is_number(subject.get(field)) and subject[field] > 0):
            raise SessionFormatError(f"{source}: subject.{field} must be a positive number")
    if subject.get("sex") not in (None, *SEXES):
        raise SessionFormatError(f"{source}: subject.sex must be one of {SEXES} or null")
    calibration = doc.get("calibration")
    if isinstance(calibration, Mapping):
        if not isinstance(calibration.get("cameras"), list) or not calibration["cameras"]:
            raise SessionFormatError(f"{source}: inline calibration needs a 'cameras' list")
    elif not (isinstance(calibration, str) and calibration):
        raise SessionFormatError(f"{source}: 'calibration' must be a path or an object")
    trials = doc.get("trials")
    if not isinstance(trials, list) or not trials:
        raise SessionFormatError(f"{source}: 'trials' must be a non-empty list")
    names: set[str] = set()
    for i, trial in enumerate(trials):
        if not isinstance(trial, Mapping):
            raise SessionFormatError(f"{source}: trial #{i} is not an object")
        name = trial.get("name")
        if not (isinstance(name, str) and name):
            raise SessionFormatError(f"{source}: trial #{i} needs a non-empty 'name'")
        if name in names:
            raise SessionFormatError(f"{source}: trial name {name!r} is used twice")
        names.add(name)
        if trial.get("kind") not in TRIAL_KINDS:
            raise SessionFormatError(f"{source}: trial {name!r}: kind must be one of {TRIAL_KINDS}")
        given = [key for key in ("videos", "keypoints") if key in trial]
        if len(given) != 1:
            raise SessionFormatError(
                f"{source}: trial {name!r} needs exactly one of 'videos' or 'keypoints'"
            )
        _paths(trial[given[0]], f"trial {name!r}: {given[0]}", source)
    if session_dir is not None:
        refs = [calibration] if isinstance(calibration, str) else []
        refs += [
            p for t in trials for key in ("videos", "keypoints") for p in t.get(key, {}).values()
        ]
        missing = [r for r in refs if not (Path(session_dir) / r).exists()]
        if missing:
            raise SessionFormatError(f"{source}: missing file(s) {', '.join(missing)}")
