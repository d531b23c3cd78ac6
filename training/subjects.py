"""Training subjects: the generic model scaled per segment, then uniformly (90-110%).

A base subject (its seed) fixes segment proportions within adult ranges; each base subject
comes in the paper's uniform variants (90, 95, 100, 105, 110%). Rendering reads the keypoints
and the 43 anatomical markers off the scaled model with OpenSim's forward kinematics, exactly
as pipeline.synthetic.trials does for the benchmark's (uniformly scaled) subjects.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Final

import numpy as np
import opensim

from pipeline.errors import ModelAssetError
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT, ROOT_PAIR
from pipeline.opensim.model import GENERIC_HEIGHT_M, marker_positions
from pipeline.synthetic.motion_types import COORDINATES
from pipeline.synthetic.subjects import BMI_RANGE, KEYPOINT_MARKERS, generic_model
from pipeline.trajectories import Coordinates
from training.placement import (
    keypoint_bodies,
    keypoint_rotations,
    read_positions_and_rotations,
    shift_keypoints,
)

UNIFORM_SCALES: Final[tuple[float, ...]] = (0.90, 0.95, 1.00, 1.05, 1.10)
#: Base size before the uniform variants, and each segment group's spread around it (lengths
#: vary ~4-5% between adults of one stature; widths a little more).
GLOBAL_RANGE: Final[tuple[float, float]] = (0.94, 1.06)
LENGTH_RANGE: Final[tuple[float, float]] = (0.93, 1.07)
WIDTH_RANGE: Final[tuple[float, float]] = (0.90, 1.10)
ASYMMETRY: Final[float] = 0.015
#: Segment groups: bodies scaled together, and which local axes are lengths vs widths.
_GROUPS: Final[dict[str, tuple[tuple[str, ...], str]]] = {
    "pelvis": (("pelvis", "sacrum"), "xyw"),
    "femur": (("femur_{s}", "patella_{s}"), "wlw"),
    "tibia": (("tibia_{s}",), "wlw"),
    "foot": (("talus_{s}", "calcn_{s}", "toes_{s}"), "lww"),
    "torso": (("torso",), "wlw"),
    "head": (("head",), "lll"),
    "humerus": (("humerus_{s}",), "wlw"),
    "forearm": (("ulna_{s}", "radius_{s}"), "wlw"),
    "hand": (("hand_{s}",), "lll"),
}
#: Stature above the head body's origin (the neck joint, 1.533 m up) in the generic model.
_HEAD_TOP_M: Final[float] = GENERIC_HEIGHT_M - 1.533
#: Every point a training sample needs: 19 model keypoints, then the 43 markers.
RENDERED: Final[tuple[str, ...]] = KEYPOINT_MARKERS + ANATOMICAL_MARKERS


@dataclass(frozen=True)
class BodySubject:
    """seed: the base subject; uniform: one of UNIFORM_SCALES. factors: per body (x, y, z)
    scale factors with the uniform variant applied; height/mass from them."""

    seed: int
    uniform: float
    factors: tuple[tuple[str, tuple[float, float, float]], ...]
    height_m: float
    mass_kg: float

    @property
    def key(self) -> str:
        return f"{self.seed}@{self.uniform:.2f}"


def _draw(lo_hi: tuple[float, float], rng: np.random.Generator) -> float:
    return float(rng.uniform(*lo_hi))


def base_factors(seed: int) -> dict[str, tuple[float, float, float]]:
    """Per-body (x, y, z) factors of base subject ``seed`` (before the uniform variant)."""
    if seed < 0:
        raise ModelAssetError(f"subject seed must be >= 0, got {seed}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5B1EC7]))
    g = _draw(GLOBAL_RANGE, rng)
    out: dict[str, tuple[float, float, float]] = {}
    for bodies, axes in _GROUPS.values():
        length, width = _draw(LENGTH_RANGE, rng), _draw(WIDTH_RANGE, rng)
        # pelvis: x depth and y height are lengths, z width; "w"/"l" pick the range per axis
        per_axis = [width if a == "w" else length for a in axes]
        sides = ("r", "l") if any("{s}" in b for b in bodies) else ("",)
        for side in sides:
            skew = 1.0 + (rng.uniform(-ASYMMETRY, ASYMMETRY) if side else 0.0)
            for b in bodies:
                out[b.format(s=side)] = tuple(g * f * skew for f in per_axis)  # type: ignore[misc]
    return out


def make_body_subject(seed: int, uniform: float = 1.0) -> BodySubject:
    """Base subject ``seed`` at ``uniform`` scale; mass from a BMI in BMI_RANGE."""
    base = base_factors(seed)
    factors = tuple(sorted((b, tuple(uniform * v for v in f)) for b, f in base.items()))
    height = _height_m(dict(factors))  # type: ignore[arg-type]
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xB0D1]))
    mass = float(rng.uniform(*BMI_RANGE)) * height**2
    return BodySubject(int(seed), float(uniform), factors, height, mass)  # type: ignore[arg-type]


def _height_m(factors: dict[str, tuple[float, float, float]]) -> float:
    """Stature: GENERIC_HEIGHT_M times the neck-over-feet ratio to the generic model for the
    part below the neck, times the head's vertical factor for the part above it."""
    neck = _neck_over_feet_m(_scaled(tuple(sorted(factors.items())), 70.0))
    head_share = _HEAD_TOP_M / GENERIC_HEIGHT_M
    ratio = neck / _generic_neck_m()
    return GENERIC_HEIGHT_M * (ratio * (1.0 - head_share) + factors["head"][1] * head_share)


@lru_cache(maxsize=1)
def _generic_neck_m() -> float:
    return _neck_over_feet_m(generic_model().clone())


def _neck_over_feet_m(model: opensim.Model) -> float:
    state = model.initSystem()
    model.realizePosition(state)
    bodies = model.getBodySet()
    feet = min(bodies.get(n).getPositionInGround(state)[1] for n in ("calcn_r", "calcn_l"))
    return float(bodies.get("head").getPositionInGround(state)[1] - feet)


def _scaled(
    factors: tuple[tuple[str, tuple[float, float, float]], ...], mass_kg: float
) -> opensim.Model:
    model = generic_model().clone()
    state = model.initSystem()
    scales = opensim.ScaleSet()
    table = dict(factors)
    for body in model.getBodySet():
        s = opensim.Scale()
        s.setSegmentName(body.getName())
        s.setScaleFactors(opensim.Vec3(*table.get(body.getName(), (1.0, 1.0, 1.0))))
        s.setApply(True)
        scales.cloneAndAppend(s)
    if not model.scale(state, scales, True, mass_kg):
        raise ModelAssetError("OpenSim could not scale the training subject's model")
    return model


@lru_cache(maxsize=8)
def subject_model(subject: BodySubject) -> opensim.Model:
    """The subject's scaled model with every synthetic marker (cached per process)."""
    return _scaled(subject.factors, subject.mass_kg)


def render(
    subject: BodySubject, coords: Coordinates, offsets_m: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates ``(T, C)`` (deg / m) -> keypoints ``(T, 20, 3)`` (KEYPOINTS order, midHip
    the mean of the hips) and markers ``(T, 43, 3)``, metres in ground.

    offsets_m: ``(19, 3)`` keypoint placement (training.placement), generic body frames,
    scaled with each body's factors; None: the keypoints where Markers_Body25 puts them.
    """
    missing = [c for c in COORDINATES if c not in coords.names]
    if missing:
        raise ModelAssetError(f"coordinates lack {', '.join(missing)}")
    model = subject_model(subject)
    if offsets_m is None:
        pos = marker_positions(model, coords, RENDERED, 60.0).positions
    else:
        bodies = tuple(dict.fromkeys(keypoint_bodies()))
        pos, rot = read_positions_and_rotations(model, coords, RENDERED, bodies)
    n_kp = len(KEYPOINT_MARKERS)
    by_name = {n: pos[:, i] for i, n in enumerate(KEYPOINT_MARKERS)}
    by_name[ROOT] = 0.5 * (by_name[ROOT_PAIR[0]] + by_name[ROOT_PAIR[1]])
    keypoints = np.stack([by_name[k] for k in KEYPOINTS], axis=1)
    if offsets_m is not None:
        factors = dict(subject.factors)
        scale = np.array([factors.get(b, (1.0, 1.0, 1.0)) for b in keypoint_bodies()])
        keypoints = shift_keypoints(keypoints, keypoint_rotations(rot, bodies), offsets_m * scale)
    return keypoints, pos[:, n_kp:]
