"""Keypoint placements: where a pose detector puts each keypoint, as offsets from ours.

Our synthetic keypoints sit where Pose2Sim's Markers_Body25.xml puts them. A real detector,
or the virtual keypoints another enhancer was trained on, puts them elsewhere, by an offset
that is roughly constant in each segment's frame (a hip keypoint is a few cm off the hip joint
centre whatever the pose). A placement is that offset per keypoint: metres, in the generic
model's body frames (x forward, y up, z right), scaled with the body on a scaled subject.

Placements are data: JSON files in ``training/placements/`` (``v03_fitted`` is made by
``python -m training.placement_fit``; ``blazepose`` from Pose2Sim's Markers_BlazePose.xml),
each saying where it came from. Random placements (per subject, per keypoint) are drawn here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Final

import numpy as np
import opensim

from pipeline.errors import ModelAssetError
from pipeline.markers import KEYPOINTS, ROOT, ROOT_PAIR
from pipeline.synthetic.subjects import KEYPOINT_MARKERS, Subject, generic_model, subject_model
from pipeline.trajectories import Coordinates

PLACEMENTS_DIR: Final[Path] = Path(__file__).parent / "placements"
#: Keypoints on the body's midline: their offset keeps z = 0 when mirrored.
MIDLINE: Final[tuple[str, ...]] = ("Neck",)


class PlacementError(ModelAssetError):
    """A placement file is missing or malformed."""


@dataclass(frozen=True)
class Placement:
    """offsets_m: ``(19, 3)`` per KEYPOINT_MARKERS, metres in the generic body frames."""

    name: str
    offsets_m: np.ndarray
    source: str

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "frame": "generic-model body frames (x forward, y up, z right), metres",
            "source": self.source,
            "offsets_m": {
                k: [round(float(v), 5) for v in o]
                for k, o in zip(KEYPOINT_MARKERS, self.offsets_m, strict=True)
            },
        }


@lru_cache(maxsize=1)
def keypoint_bodies() -> tuple[str, ...]:
    """The body each of KEYPOINT_MARKERS is fixed to (``pelvis`` for RHip ...)."""
    markers = generic_model().getMarkerSet()
    return tuple(markers.get(k).getParentFrame().getName() for k in KEYPOINT_MARKERS)


def load_placement(name: str) -> Placement:
    """A placement from ``training/placements/<name>.json``; keypoints it omits stay put."""
    path = PLACEMENTS_DIR / f"{name}.json"
    if not path.is_file():
        known = sorted(p.stem for p in PLACEMENTS_DIR.glob("*.json"))
        raise PlacementError(f"no placement {name!r}; known: {', '.join(known)}")
    data = json.loads(path.read_text())
    offsets = np.zeros((len(KEYPOINT_MARKERS), 3))
    unknown = [k for k in data["offsets_m"] if k not in KEYPOINT_MARKERS]
    if unknown:
        raise PlacementError(f"{path.name}: unknown keypoints {', '.join(unknown)}")
    for k, v in data["offsets_m"].items():
        offsets[KEYPOINT_MARKERS.index(k)] = v
    return Placement(data["name"], offsets, data["source"])


def mirrored(sided: dict[str, np.ndarray]) -> np.ndarray:
    """``{"Hip": (3,), "Neck": (3,), ...}`` right-side / midline offsets -> ``(19, 3)``:
    the left keypoint gets the right one's offset with z negated; midline z is zeroed."""
    out = np.zeros((len(KEYPOINT_MARKERS), 3))
    for i, k in enumerate(KEYPOINT_MARKERS):
        if k in MIDLINE:
            out[i] = [sided[k][0], sided[k][1], 0.0]
        else:
            o = np.asarray(sided[k[1:]], float)
            out[i] = o if k[0] == "R" else o * [1.0, 1.0, -1.0]
    return out


def random_offsets(rng: np.random.Generator, lo_m: float, hi_m: float) -> np.ndarray:
    """``(19, 3)`` independent offsets: uniform direction, length uniform in [lo, hi]."""
    d = rng.normal(size=(len(KEYPOINT_MARKERS), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * rng.uniform(lo_m, hi_m, size=(len(KEYPOINT_MARKERS), 1))


def read_positions_and_rotations(
    model: opensim.Model, coords: Coordinates, names: tuple[str, ...], bodies: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics: ``(T, M, 3)`` ground positions of markers ``names`` and
    ``(T, B, 3, 3)`` body-to-ground rotations of ``bodies``, one pass over the frames."""
    state = model.initSystem()
    cset = model.getCoordinateSet()
    rotational = opensim.Coordinate.Rotational
    columns = [(cset.get(n), cset.get(n).getMotionType() == rotational) for n in coords.names]
    markers = [model.getMarkerSet().get(n) for n in names]
    body_set = model.getBodySet()
    frames = [body_set.get(b) for b in bodies]
    n = coords.values.shape[0]
    pos = np.empty((n, len(names), 3))
    rot = np.empty((n, len(bodies), 3, 3))
    for t, row in enumerate(coords.values):
        for (coord, is_rot), v in zip(columns, row, strict=True):
            coord.setValue(state, float(np.radians(v) if is_rot else v), False)
        model.realizePosition(state)
        for k, marker in enumerate(markers):
            pos[t, k] = marker.getLocationInGround(state).to_numpy()
        for k, body in enumerate(frames):
            m = body.getTransformInGround(state).R().asMat33()
            rot[t, k] = [[m.get(i, j) for j in range(3)] for i in range(3)]
    return pos, rot


def keypoint_rotations(rot_by_body: np.ndarray, bodies: tuple[str, ...]) -> np.ndarray:
    """``(T, B, 3, 3)`` body rotations -> ``(T, 19, 3, 3)``, one per KEYPOINT_MARKERS."""
    return rot_by_body[:, [bodies.index(b) for b in keypoint_bodies()]]


def shift_keypoints(
    keypoints: np.ndarray, rotations: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """Move each keypoint by its body-frame offset.

    keypoints: ``(T, 20, 3)`` in KEYPOINTS order; rotations: ``(T, 19, 3, 3)`` per
    KEYPOINT_MARKERS; offsets: ``(19, 3)`` metres in the (scaled) body frames. midHip is
    recomputed as the mean of the moved hips. Returns ``(T, 20, 3)``.
    """
    if offsets.shape != (len(KEYPOINT_MARKERS), 3):
        raise PlacementError(f"offsets must be (19, 3), got {offsets.shape}")
    out = keypoints.copy()
    idx = [KEYPOINTS.index(k) for k in KEYPOINT_MARKERS]
    out[:, idx] += np.einsum("tkij,kj->tki", rotations, offsets)
    hips = [KEYPOINTS.index(k) for k in ROOT_PAIR]
    out[:, KEYPOINTS.index(ROOT)] = out[:, hips].mean(axis=1)
    return out


@lru_cache(maxsize=8)
def _bench_model(subject: Subject) -> opensim.Model:
    return subject_model(subject)


def trial_rotations(subject: Subject, coords: Coordinates) -> np.ndarray:
    """``(T, 19, 3, 3)`` keypoint body rotations of a synthetic subject's trial."""
    bodies = tuple(dict.fromkeys(keypoint_bodies()))
    _, rot = read_positions_and_rotations(_bench_model(subject), coords, (), bodies)
    return keypoint_rotations(rot, bodies)


#: Training placements. "none": ours (Markers_Body25). "random": per keypoint, a uniform
#: direction and a length uniform in RANDOM_RANGE_M. A placement file's name: its offsets plus
#: a per-clip jitter up to JITTER_M (detectors vary with clothing and build). Sizes: Nakano et
#: al. 2020 (Front. Sports Act. Living 2:50; OpenPose, 5 cameras, vs marker-based joint
#: centres) found 80% of joint position errors under 30 mm and 10% over 40 mm; our fit of
#: v0.3's placement (v03_fitted.json) moves keypoints 6-39 mm, hips and shoulders the most.
RANDOM_RANGE_M: Final[tuple[float, float]] = (0.0, 0.04)
JITTER_M: Final[float] = 0.01
BUILTIN_PLACEMENTS: Final[tuple[str, ...]] = ("none", "random")


def check_mix(mix: tuple[tuple[str, float], ...]) -> None:
    """Refuse unknown placement names and non-positive shares."""
    for name, share in mix:
        if share <= 0:
            raise PlacementError(f"placement {name!r} needs a share > 0, got {share}")
        if name not in BUILTIN_PLACEMENTS:
            load_placement(name)


def draw_offsets(
    mix: tuple[tuple[str, float], ...], rng: np.random.Generator
) -> tuple[str, np.ndarray | None]:
    """One clip's placement: its name and ``(19, 3)`` offsets (None for ours)."""
    if not mix:
        return "none", None
    shares = np.array([s for _, s in mix], float)
    name = mix[int(rng.choice(len(mix), p=shares / shares.sum()))][0]
    if name == "none":
        return name, None
    if name == "random":
        return name, random_offsets(rng, *RANDOM_RANGE_M)
    return name, load_placement(name).offsets_m + random_offsets(rng, 0.0, JITTER_M)
