"""Synthetic subjects: a seed fixes a virtual subject, the uniformly scaled Pose2Sim "simple"
model with a plausible mass, carrying every point a synthetic trial reads: the 43 anatomical
"_study" markers (Markers_LSTM.xml), the video keypoints where pose estimators put them
(Markers_Body25.xml), foot-sole points and a few skin points that decide what touches the
floor (pipeline.synthetic.trials).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Final

import numpy as np
import opensim

from models.registry import load_registry
from pipeline.errors import ModelAssetError, MotionLibraryError
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT
from pipeline.model_assets import registry_errors
from pipeline.opensim.model import GENERIC_HEIGHT_M, MODEL_FILE, MODEL_NAME
from pipeline.synthetic.motion_types import COORDINATES

SCALE_RANGE: Final[tuple[float, float]] = (0.9, 1.1)
BMI_RANGE: Final[tuple[float, float]] = (19.0, 28.0)
#: The 19 keypoints that are markers on the model; midHip is computed from ROOT_PAIR.
KEYPOINT_MARKERS: Final[tuple[str, ...]] = tuple(k for k in KEYPOINTS if k != ROOT)
_SUBJECT_STREAM = 1
#: Name prefixes of the marker-like points that only place the body on the floor.
SOLE_PREFIX, SURFACE_PREFIX = "_sole_", "_surface_"
#: Extra skin points (generic-model frames, metres) that only decide what touches the floor
#: when lying; rough anthropometric estimates where no marker sits on the body's surface.
_SURFACE_POINTS: Final[dict[str, tuple[str, tuple[float, float, float]]]] = {
    "occiput": ("head", (-0.09, 0.08, 0.0)),
    "forehead": ("head", (0.10, 0.09, 0.0)),
    "scapula_r": ("torso", (-0.11, 0.25, 0.07)),
    "scapula_l": ("torso", (-0.11, 0.25, -0.07)),
    "chest_r": ("torso", (0.12, 0.22, 0.07)),
    "chest_l": ("torso", (0.12, 0.22, -0.07)),
    "belly": ("torso", (0.10, 0.05, 0.0)),
    "sacrum": ("pelvis", (-0.17, -0.04, 0.0)),
    "buttock_r": ("pelvis", (-0.19, -0.10, 0.08)),
    "buttock_l": ("pelvis", (-0.19, -0.10, -0.08)),
}


@dataclass(frozen=True)
class Subject:
    """A virtual subject; it depends on the seed only, so every motion of a seed shares it."""

    seed: int
    scale: float
    height_m: float
    mass_kg: float


def make_subject(seed: int) -> Subject:
    """The subject of ``seed``: scale in SCALE_RANGE, height = GENERIC_HEIGHT_M * scale,
    mass from a BMI in BMI_RANGE."""
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise MotionLibraryError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _SUBJECT_STREAM]))
    scale = float(rng.uniform(*SCALE_RANGE))
    height_m = GENERIC_HEIGHT_M * scale
    return Subject(int(seed), scale, height_m, float(rng.uniform(*BMI_RANGE)) * height_m**2)


def _marker_file(path: Path, names: tuple[str, ...]) -> dict[str, tuple[str, tuple[float, ...]]]:
    """(body, location) of ``names`` in an OpenSim marker-set XML."""
    found = {}
    for m in ET.parse(path).getroot().iter("Marker"):
        frame, loc = m.findtext("socket_parent_frame"), m.findtext("location")
        if m.get("name") in names and frame and loc:
            found[m.get("name")] = (frame.rsplit("/", 1)[-1], tuple(float(x) for x in loc.split()))
    missing = [n for n in names if n not in found]
    if missing:
        raise ModelAssetError(
            f"{path.name} lacks markers {', '.join(missing)}; "
            "re-install with `markerflow models fetch --force`"
        )
    return found


@lru_cache(maxsize=1)
@registry_errors()
def generic_model() -> opensim.Model:
    """The generic model with every synthetic marker added and all coordinates unclamped.

    Loaded once per process; callers clone it. Sole points are the model's foot contact
    sphere centres (1 cm below the calcaneus origin, i.e. under the heel pad).
    """
    opensim.Logger.setLevelString("error")
    entry = load_registry().get(MODEL_NAME)
    model = opensim.Model(str(entry.file(MODEL_FILE)))
    coords = model.getCoordinateSet()
    names = tuple(coords.get(i).getName() for i in range(coords.getSize()))
    if names != COORDINATES:
        raise ModelAssetError(
            f"{MODEL_NAME} coordinates differ from pipeline.synthetic.motion_types.COORDINATES"
            f" ({len(names)} vs {len(COORDINATES)}); wrong model version?"
        )
    for i in range(coords.getSize()):
        coords.get(i).set_clamped(False)
    bodies = model.getBodySet()
    points = _marker_file(entry.file("Markers_LSTM.xml"), ANATOMICAL_MARKERS)
    points |= _marker_file(entry.file("Markers_Body25.xml"), KEYPOINT_MARKERS)
    points |= {SURFACE_PREFIX + k: v for k, v in _SURFACE_POINTS.items()}
    for name, (body, loc) in points.items():
        model.addMarker(opensim.Marker(name, bodies.get(body), opensim.Vec3(*loc)))
    spheres = model.getContactGeometrySet()
    for i in range(spheres.getSize()):
        g = spheres.get(i)
        if g.getConcreteClassName() == "ContactSphere":
            model.addMarker(
                opensim.Marker(SOLE_PREFIX + g.getName(), g.getFrame(), g.get_location())
            )
    if not any(
        model.getMarkerSet().get(i).getName().startswith(SOLE_PREFIX)
        for i in range(model.getMarkerSet().getSize())
    ):
        raise ModelAssetError(f"{MODEL_NAME} has no foot contact spheres to define the soles")
    model.finalizeConnections()
    return model


def subject_model(subject: Subject) -> opensim.Model:
    """A new copy of the subject's scaled model (markers included), e.g. to print as .osim."""
    model = generic_model().clone()
    state = model.initSystem()
    scales = opensim.ScaleSet()
    bodies = model.getBodySet()
    for i in range(bodies.getSize()):
        s = opensim.Scale()
        s.setSegmentName(bodies.get(i).getName())
        s.setScaleFactors(opensim.Vec3(subject.scale, subject.scale, subject.scale))
        s.setApply(True)
        scales.cloneAndAppend(s)
    if not model.scale(state, scales, True, subject.mass_kg):
        raise ModelAssetError(f"OpenSim could not scale {MODEL_NAME} by {subject.scale:.3f}")
    return model
