"""bench speed's inputs from the real sample's keypoints: its session, and a second person in
some of its views (the multi-person input)."""

from __future__ import annotations

import json
from pathlib import Path

#: add_bystander's second person: per camera index, where its keypoints come from (the
#: camera itself or another camera) and whether it comes first in the frame's list.
_BYSTANDERS = {1: (1, True), 2: (0, False), 3: (3, False)}
#: How far sideways the bystander stands, in subject heights (about 1.5 m at 1.72 m).
_SIDEWAYS_HEIGHTS = 0.87


def add_bystander(keypoints_dir: Path, calibration: Path, out: Path) -> Path:
    """The demo's ``camNN.npz`` with a second person in the middle 60% of the frames of
    cameras 2-4, in ``(T, 2, K, 3)`` NPZs under ``out``: a bystander the subject must be told
    from. Cameras 2 and 4 see their own track shifted about 1.5 m sideways in the image
    (listed first in camera 2); camera 3 sees camera 1's track, shifted the same way. The
    shift goes toward the side with more room; what falls outside the image is not seen."""
    import numpy as np

    from pipeline.camera import load_cameras

    widths = {cam.name: cam.image_size[0] for cam in load_cameras(calibration)}
    cams = sorted(keypoints_dir.glob("cam[0-9][0-9].npz"))
    tracks, layouts, fps = [], [], []
    for path in cams:
        with np.load(path, allow_pickle=False) as data:
            tracks.append(np.asarray(data["keypoints"], dtype=float))
            layouts.append(str(data["layout"]))
            fps.append(data["fps"] if "fps" in data.files else None)
    out.mkdir(parents=True, exist_ok=True)
    for c, (path, kp) in enumerate(zip(cams, tracks, strict=True)):
        people = np.full((kp.shape[0], 2, *kp.shape[1:]), np.nan)
        people[:, 0] = kp
        if c in _BYSTANDERS:
            source, first = _BYSTANDERS[c]
            n = min(len(kp), len(tracks[source]))
            frames = np.arange(n // 5, n - n // 5)
            ghost = tracks[source][frames].copy()
            seen = ghost[..., 2] > 0
            xs, ys = np.where(seen, ghost[..., 0], np.nan), np.where(seen, ghost[..., 1], np.nan)
            height_px = np.nanmedian(np.nanmax(ys, axis=1) - np.nanmin(ys, axis=1))
            width = widths[path.stem]
            side = -1.0 if np.nanmedian(xs) > width / 2 else 1.0
            ghost[..., 0] += side * _SIDEWAYS_HEIGHTS * height_px
            outside = (ghost[..., 0] < 0) | (ghost[..., 0] >= width)
            ghost[outside] = (np.nan, np.nan, 0.0)
            people[frames, 1] = ghost
            if first:
                people[frames] = people[frames, ::-1]
        extra = {} if fps[c] is None else {"fps": fps[c]}
        np.savez(out / path.name, keypoints=people, layout=np.str_(layouts[c]), **extra)
    return out


def demo_session(
    keypoints_dir: Path,
    calibration: Path,
    out: Path,
    height_m: float,
    mass_kg: float,
    static: bool = True,
) -> Path:
    """A session.json over the Pose2Sim demo's BODY_25 keypoints (``camNN.npz``); with
    ``static``, its trial also as the static one (the steps' timings scale on it)."""
    keypoints_dir, calibration = keypoints_dir.resolve(), calibration.resolve()
    cams = sorted(p.stem for p in keypoints_dir.glob("cam[0-9][0-9].npz"))
    if len(cams) < 2:
        raise FileNotFoundError(f"no camNN.npz keypoints in {keypoints_dir}")
    sources = {c: str(keypoints_dir / f"{c}.npz") for c in cams}
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": height_m, "mass_kg": mass_kg, "sex": None},
        "calibration": str(calibration),
        "sync": "none",  # Pose2Sim's Demo_SinglePerson is hardware-synced
        "trials": [
            *([{"name": "static", "kind": "static", "keypoints": sources}] if static else []),
            {"name": "demo", "kind": "dynamic", "keypoints": sources},
        ],
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "session.json").write_text(json.dumps(doc, indent=2))
    return out
