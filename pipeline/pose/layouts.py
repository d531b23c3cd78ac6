"""2D keypoint layouts (native index order) and their mapping to markerflow's 20 KEYPOINTS.

Names are CamelCase with an ``L``/``R`` side prefix, as in :data:`pipeline.markers.KEYPOINTS`,
so that a layout's flip pairs follow from its names. The mapping to markerflow's keypoints
takes a keypoint by name where the layout has it; ``Neck`` is the mid-shoulder where the
layout lacks a neck and ``midHip`` is always the mid-hip (:data:`pipeline.markers.ROOT_PAIR`).
A derived point's confidence is the minimum of its sources'.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np

from pipeline.errors import InputShapeError, NoFootKeypointsError, UnknownLayoutError
from pipeline.markers import KEYPOINTS, ROOT, ROOT_PAIR
from pipeline.pose.blazepose_decoding import SMALL_TOE_RULE

FOOT_KEYPOINTS: Final[tuple[str, ...]] = tuple(
    f"{side}{part}" for part in ("Heel", "SmallToe", "BigToe") for side in "RL"
)

_COCO17 = (
    "Nose",
    "LEye",
    "REye",
    "LEar",
    "REar",
    "LShoulder",
    "RShoulder",
    "LElbow",
    "RElbow",
    "LWrist",
    "RWrist",
    "LHip",
    "RHip",
    "LKnee",
    "RKnee",
    "LAnkle",
    "RAnkle",
)
_HALPE26 = _COCO17 + (
    "Head",
    "Neck",
    "Hip",
    "LBigToe",
    "RBigToe",
    "LSmallToe",
    "RSmallToe",
    "LHeel",
    "RHeel",
)
_BODY25 = (
    "Nose",
    "Neck",
    "RShoulder",
    "RElbow",
    "RWrist",
    "LShoulder",
    "LElbow",
    "LWrist",
    "MidHip",
    "RHip",
    "RKnee",
    "RAnkle",
    "LHip",
    "LKnee",
    "LAnkle",
    "REye",
    "LEye",
    "REar",
    "LEar",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
)
#: BlazePose GHUM's 33 landmarks (MediaPipe's order; ``FootIndex`` is its foot_index), then
#: the two small toes it lacks, derived by :data:`~pipeline.pose.blazepose_decoding.SMALL_TOE_RULE`.
_BLAZEPOSE33 = (
    "Nose",
    *(f"L{p}" for p in ("EyeInner", "Eye", "EyeOuter")),
    *(f"R{p}" for p in ("EyeInner", "Eye", "EyeOuter")),
    "LEar",
    "REar",
    "LMouth",
    "RMouth",
    *(
        f"{side}{part}"
        for part in (
            "Shoulder",
            "Elbow",
            "Wrist",
            "Pinky",
            "Index",
            "Thumb",
            "Hip",
            "Knee",
            "Ankle",
            "Heel",
            "FootIndex",
        )
        for side in "LR"
    ),
    "RSmallToe",
    "LSmallToe",
)
#: Layout names standing in for a markerflow keypoint of another name.
_BLAZEPOSE_ALIASES: Final[dict[str, str]] = {"RBigToe": "RFootIndex", "LBigToe": "LFootIndex"}
#: OpenPose's experimental BODY_25B: COCO-17's order, then its upper neck and head top (not
#: BODY_25's neck at the shoulders' midpoint, so ``Neck`` is derived from the shoulders), then
#: the feet. As in OpenPose's ``poseParameters`` and Pose2Sim's ``skeletons.BODY_25B``.
_BODY25B = _COCO17 + (
    "UpperNeck",
    "HeadTop",
    "LBigToe",
    "LSmallToe",
    "LHeel",
    "RBigToe",
    "RSmallToe",
    "RHeel",
)
_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
_HAND = ("HandRoot",) + tuple(f"{f}{i}" for f in _FINGERS for i in range(1, 5))
_WHOLEBODY133 = (
    _COCO17
    + ("LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel")
    + tuple(f"Face{i}" for i in range(68))
    + tuple(f"L{p}" for p in _HAND)
    + tuple(f"R{p}" for p in _HAND)
)
#: Mirror pairs of the 68 iBUG face landmarks (jaw, brows, nostrils, eyes, mouth).
_FACE_MIRROR: Final[tuple[tuple[int, int], ...]] = (
    *((i, 16 - i) for i in range(8)),
    *((17 + i, 26 - i) for i in range(5)),
    (31, 35),
    (32, 34),
    (36, 45),
    (37, 44),
    (38, 43),
    (39, 42),
    (40, 47),
    (41, 46),
    (48, 54),
    (49, 53),
    (50, 52),
    (55, 59),
    (56, 58),
    (60, 64),
    (61, 63),
    (65, 67),
)


@dataclass(frozen=True)
class Layout:
    """A keypoint layout: names in native index order and how each markerflow keypoint is made.

    ``sources[j]`` holds the layout indices averaged into ``KEYPOINTS[j]`` (one index: taken
    as is; two: their midpoint; none: the layout lacks it and it comes out NaN).
    """

    name: str
    names: tuple[str, ...]
    flip_pairs: tuple[tuple[int, int], ...]
    sources: tuple[tuple[int, ...], ...] = field(repr=False)
    #: (keypoint name, how it is made) for keypoints the model does not detect but the
    #: estimator derives from others; reports carry this so nobody mistakes them for detections.
    derived: tuple[tuple[str, str], ...] = ()

    @property
    def n_keypoints(self) -> int:
        return len(self.names)

    @property
    def has_feet(self) -> bool:
        """Whether every heel and toe keypoint the enhancer's body model needs is present."""
        return all(self.sources[KEYPOINTS.index(n)] for n in FOOT_KEYPOINTS)

    def flip_indices(self) -> np.ndarray:
        """``(K,)`` index of each keypoint's mirror partner (itself when it has none)."""
        return flip_indices(self.flip_pairs, self.n_keypoints)


def flip_indices(pairs: tuple[tuple[int, int], ...], n_keypoints: int) -> np.ndarray:
    """``(K,)`` index of each keypoint's partner in ``pairs`` (itself when it has none)."""
    perm = np.arange(n_keypoints)
    for a, b in pairs:
        perm[a], perm[b] = b, a
    return perm


def _flip_pairs(names: tuple[str, ...], face_offset: int | None) -> tuple[tuple[int, int], ...]:
    lookup = {n: i for i, n in enumerate(names)}
    pairs = []
    for i, n in enumerate(names):
        if n.startswith("L") and n[1:2].isupper() and f"R{n[1:]}" in lookup:
            pairs.append((i, lookup[f"R{n[1:]}"]))
    if face_offset is not None:
        pairs += [(face_offset + a, face_offset + b) for a, b in _FACE_MIRROR]
    return tuple(sorted(pairs))


def _sources(
    names: tuple[str, ...], aliases: dict[str, str] | None = None
) -> tuple[tuple[int, ...], ...]:
    lookup = {n: i for i, n in enumerate(names)}
    for target, native in (aliases or {}).items():
        lookup[target] = lookup[native]
    out = []
    for target in KEYPOINTS:
        if target == ROOT:
            out.append(tuple(lookup[n] for n in ROOT_PAIR))
        elif target == "Neck" and "Neck" not in lookup:
            out.append((lookup["RShoulder"], lookup["LShoulder"]))
        else:
            out.append((lookup[target],) if target in lookup else ())
    return tuple(out)


def _layout(name: str, names: tuple[str, ...], face_offset: int | None = None) -> Layout:
    return Layout(name, names, _flip_pairs(names, face_offset), _sources(names))


COCO_WHOLEBODY_133: Final[Layout] = _layout("coco-wholebody-133", _WHOLEBODY133, face_offset=23)
HALPE_26: Final[Layout] = _layout("halpe-26", _HALPE26)
BODY_25: Final[Layout] = _layout("body-25", _BODY25)
BODY_25B: Final[Layout] = _layout("body-25b", _BODY25B)
COCO_17: Final[Layout] = _layout("coco-17", _COCO17)
BLAZEPOSE_33: Final[Layout] = Layout(
    "blazepose-33",
    _BLAZEPOSE33,
    _flip_pairs(_BLAZEPOSE33, None),
    _sources(_BLAZEPOSE33, _BLAZEPOSE_ALIASES),
    derived=(("RSmallToe", SMALL_TOE_RULE), ("LSmallToe", SMALL_TOE_RULE)),
)
LAYOUTS: Final[dict[str, Layout]] = {
    lay.name: lay
    for lay in (COCO_WHOLEBODY_133, HALPE_26, BODY_25, BODY_25B, COCO_17, BLAZEPOSE_33)
}
_ALIASES: Final[dict[str, str]] = {
    "coco133": "coco-wholebody-133",
    "cocowholebody": "coco-wholebody-133",
    "wholebody": "coco-wholebody-133",
    "halpe": "halpe-26",
    "halpe26": "halpe-26",
    "body25": "body-25",
    "body25b": "body-25b",
    "openpose": "body-25",
    "coco": "coco-17",
    "coco17": "coco-17",
    "blazepose": "blazepose-33",
    "mediapipe": "blazepose-33",
}


def get_layout(name: str) -> Layout:
    """Layout by name; case, ``-`` and ``_`` are ignored (``COCO_133``, ``halpe26`` work too)."""
    if name in LAYOUTS:
        return LAYOUTS[name]
    key = name.lower().replace("-", "").replace("_", "")
    for known in LAYOUTS:
        if known.replace("-", "") == key:
            return LAYOUTS[known]
    if key in _ALIASES:
        return LAYOUTS[_ALIASES[key]]
    raise UnknownLayoutError(f"unknown keypoint layout {name!r}; use one of: {', '.join(LAYOUTS)}")


def layout_for_count(n_keypoints: int) -> Layout:
    """The layout with ``n_keypoints`` keypoints (133, 26, 25, 17 or 35). 25 is BODY_25; BODY_25B
    has 25 too, which only the points themselves tell apart
    (:func:`pipeline.pose.keypoint_files.body25_variant`)."""
    for lay in LAYOUTS.values():
        if lay.n_keypoints == n_keypoints:
            return lay
    counts = ", ".join(f"{lay.n_keypoints} ({lay.name})" for lay in LAYOUTS.values())
    raise UnknownLayoutError(
        f"{n_keypoints} keypoints per person matches no known layout ({counts}); "
        "pass the layout explicitly"
    )


def require_feet(layout: Layout) -> None:
    """Raise :class:`NoFootKeypointsError` when the layout cannot feed the enhancer's body model."""
    if layout.has_feet:
        return
    missing = [n for n in FOOT_KEYPOINTS if not layout.sources[KEYPOINTS.index(n)]]
    raise NoFootKeypointsError(
        f"{layout.name} has no foot keypoints: the marker enhancer's body model cannot run; "
        f"use a whole-body (coco-wholebody-133) or HALPE-26 model (missing: {', '.join(missing)})"
    )


def to_markerflow(keypoints: np.ndarray, layout: Layout) -> np.ndarray:
    """``(..., K, 3)`` keypoints in ``layout`` -> ``(..., 20, 3)`` in :data:`KEYPOINTS` order.

    x, y of a derived point are its sources' mean and its confidence their minimum. A point
    the layout lacks, or whose source is NaN, comes out as ``(NaN, NaN, 0)``.
    """
    kp = np.asarray(keypoints, dtype=float)
    if kp.ndim < 2 or kp.shape[-2:] != (layout.n_keypoints, 3):
        raise InputShapeError(
            f"keypoints have shape {kp.shape}; {layout.name} needs (..., {layout.n_keypoints}, 3)"
        )
    missing = layout.n_keypoints  # index of an appended (NaN, NaN, 0) column
    padded = np.concatenate([kp, np.full((*kp.shape[:-2], 1, 3), np.nan)], axis=-2)
    padded[..., missing, 2] = 0.0
    first = np.array([s[0] if s else missing for s in layout.sources])
    second = np.array([s[-1] if s else missing for s in layout.sources])
    a, b = padded[..., first, :], padded[..., second, :]
    out = np.empty((*kp.shape[:-2], len(KEYPOINTS), 3))
    out[..., :2] = 0.5 * (a[..., :2] + b[..., :2])
    out[..., 2] = np.minimum(a[..., 2], b[..., 2])
    bad = np.isnan(out[..., :2]).any(axis=-1)
    out[bad] = (np.nan, np.nan, 0.0)
    return out
