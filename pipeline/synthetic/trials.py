"""Synthetic trials: the ground truth every benchmark is scored against.

A seed fixes a virtual subject (pipeline.synthetic.subjects) and the motion's parameters. For
each frame the truth coordinates are set on the subject's model and every marker is read in
ground: the 43 anatomical "_study" markers (Markers_LSTM.xml) and the video keypoints where
pose estimators put them (Markers_Body25.xml; midHip is the mean of RHip and LHip). The pelvis
translation is then solved so that the feet stay on the floor (see
pipeline.synthetic.motion_types.Support). Gaussian noise on the keypoints imitates a pose
estimator.

Coordinates of the subject's model are unclamped: the truth is exactly what is rendered, and
some motions leave the generic ranges (pipeline.synthetic.motion_types.EXCEEDS_MODEL_RANGE).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Final

import numpy as np
import opensim
from scipy.ndimage import gaussian_filter1d

from pipeline.errors import MotionLibraryError
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import write_mot
from pipeline.io.trc import write_trc
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT, ROOT_PAIR
from pipeline.opensim.model import MODEL_NAME
from pipeline.synthetic.motion_types import (
    COORDINATES,
    GRAVITY_MPS2,
    TRANSLATIONS,
    Motion,
    Support,
)
from pipeline.synthetic.motions import MOTIONS, generate_motion, motion_rng
from pipeline.synthetic.subjects import (
    KEYPOINT_MARKERS,
    SOLE_PREFIX,
    Subject,
    make_subject,
    subject_model,
)
from pipeline.trajectories import Coordinates, MarkerTrajectories

GENERATOR_VERSION: Final[str] = "synthetic-1"
_NOISE_STREAM = 2
#: Horizontal anchoring: sole points within a few mm of the lowest carry the body's weight.
_CONTACT_SOFTNESS_M: Final[float] = 0.004
#: Lowest sole point of a swing foot is kept this far above the floor (real gait: ~1-2 cm).
_SWING_CLEARANCE_M: Final[float] = 0.015
_PROBE_DEG, _MAX_LIFT_DEG = 5.0, 15.0


@dataclass(frozen=True)
class SyntheticTrial:
    """One motion of one subject. keypoints/keypoints_clean: the 20 KEYPOINTS in order;
    markers: the 43 ANATOMICAL_MARKERS in order; coordinates: the truth (deg / m)."""

    motion: str
    seed: int
    noise_mm: float
    rate_hz: float
    subject: Subject
    coordinates: Coordinates
    keypoints: MarkerTrajectories
    keypoints_clean: MarkerTrajectories
    markers: MarkerTrajectories


@dataclass(frozen=True)
class _Rig:
    """A subject's realized model with handles to read it fast (one per scale, cached)."""

    model: opensim.Model
    state: opensim.State
    coordinates: tuple[opensim.Coordinate, ...]
    rotational: np.ndarray  # (C,) bool
    markers: tuple[opensim.Marker, ...]
    names: tuple[str, ...]

    def index(self, names: tuple[str, ...]) -> list[int]:
        return [self.names.index(n) for n in names]

    def prefixed(self, prefix: str) -> list[int]:
        return [i for i, n in enumerate(self.names) if n.startswith(prefix)]


@lru_cache(maxsize=8)
def _rig(subject: Subject) -> _Rig:
    model = subject_model(subject)
    state = model.initSystem()
    cs, ms = model.getCoordinateSet(), model.getMarkerSet()
    coords = tuple(cs.get(i) for i in range(cs.getSize()))
    rotational = np.array([c.getMotionType() == opensim.Coordinate.Rotational for c in coords])
    markers = tuple(ms.get(i) for i in range(ms.getSize()))
    return _Rig(model, state, coords, rotational, markers, tuple(m.getName() for m in markers))


def _forward(rig: _Rig, values: np.ndarray) -> np.ndarray:
    """Marker positions in ground, ``(T, C)`` coordinates (deg / m) -> ``(T, M, 3)`` metres."""
    q = np.where(rig.rotational, np.deg2rad(values), values)
    out = np.empty((q.shape[0], len(rig.markers), 3))
    model, state = rig.model, rig.state
    for k in range(q.shape[0]):
        for coord, v in zip(rig.coordinates, q[k], strict=True):
            coord.setValue(state, float(v), False)
        model.realizePosition(state)
        for j, marker in enumerate(rig.markers):
            out[k, j] = marker.getLocationInGround(state).to_numpy()
    return out


def _ballistic(ty: np.ndarray, lowest: np.ndarray, flight: np.ndarray, rate_hz: float) -> None:
    """Replace the pelvis height over each flight (True runs of ``flight``) by free fall.

    ty: ``(T,)`` pelvis height that keeps the lowest sole point on the floor (edited in place);
    lowest: ``(T,)`` that same floor bound. Bounded flights join take-off and landing exactly;
    a flight cut by the trial's end keeps the take-off velocity and never goes below the floor.
    """
    edges = np.flatnonzero(np.diff(np.concatenate(([0], flight.astype(int), [0]))))
    for a, b in zip(edges[::2], edges[1::2], strict=True):  # flight frames a .. b-1
        if a == 0 and b == ty.size:
            return  # never in contact: leave the feet on the floor
        if a > 0 and b < ty.size:
            dur = (b - a + 1) / rate_hz
            y0, v0 = ty[a - 1], (ty[b] - ty[a - 1] + 0.5 * GRAVITY_MPS2 * dur**2) / dur
            s = (np.arange(a, b) - (a - 1)) / rate_hz
        elif a > 0:  # open at the end
            y0, v0 = ty[a - 1], (ty[a - 1] - ty[max(a - 2, 0)]) * rate_hz
            s = (np.arange(a, b) - (a - 1)) / rate_hz
        else:  # open at the start: run the landing backwards in time
            y0, v0 = ty[b], -(ty[min(b + 1, ty.size - 1)] - ty[b]) * rate_hz
            s = (b - np.arange(a, b)) / rate_hz
        ty[a:b] = np.maximum(y0 + v0 * s - 0.5 * GRAVITY_MPS2 * s**2, lowest[a:b])


def _ground(motion: Motion, rel: np.ndarray, rig: _Rig, scale: float, rate_hz: float) -> np.ndarray:
    """Pelvis translation ``(T, 3)`` that puts the motion on the floor.

    rel: ``(T, M, 3)`` marker positions with zero pelvis translation.
    FEET: each weight-bearing foot's lowest sole point is on the floor (blended by the plan's
    foot weights, so the pelvis never jumps when a foot strikes or lifts), and its
    weight-bearing sole points do not slide (the pelvis moves by minus their displacement);
    flight is ballistic, carrying the stance velocity or the plan's forward speed.
    BODY: the lowest point of the whole body is on the floor; the path is the motion's.
    """
    n = rel.shape[0]
    trans = np.zeros((n, 3))
    floor = motion.floor_m * scale
    if motion.spec.support is Support.BODY:
        tr = [COORDINATES.index(t) for t in TRANSLATIONS]
        trans[:, [0, 2]] = motion.coordinates.values[:, [tr[0], tr[2]]] * scale
        trans[:, 1] = floor - rel[:, :, 1].min(axis=1)
        return trans
    total = motion.foot_weight.sum(axis=1)
    share = motion.foot_weight / np.where(total > 0, total, 1.0)[:, None]  # (T, 2)
    lifted = np.zeros(n)
    step = np.zeros((n - 1, 2))
    for col, side in enumerate(("_r", "_l")):
        sole = rel[:, [i for i in rig.prefixed(SOLE_PREFIX) if rig.names[i].endswith(side)]]
        low = sole[:, :, 1].min(axis=1)
        lifted += share[:, col] * (floor - low)
        # The sole points near the lowest bear the weight: the foot rolls heel to toe on them.
        w = np.exp(-(sole[:, :, 1] - low[:, None]) / _CONTACT_SOFTNESS_M)
        w /= w.sum(axis=1, keepdims=True)
        w = 0.5 * (w[1:] + w[:-1]) * (0.5 * (share[1:, col] + share[:-1, col]))[:, None]
        step -= (w[:, :, None] * np.diff(sole[:, :, [0, 2]], axis=0)).sum(axis=1)
    contact = total > 0
    both = contact[1:] & contact[:-1]
    if both.any() and not both.all():
        k = np.arange(n - 1)
        for axis in (0, 1):
            step[~both, axis] = np.interp(k[~both], k[both], step[both, axis])
    psi = np.deg2rad(motion.heading_deg[1:])
    forced = ~both & np.isfinite(motion.flight_speed_mps[1:])
    speed = motion.flight_speed_mps[1:][forced] * scale / rate_hz
    step[forced] = np.stack([np.cos(psi[forced]), -np.sin(psi[forced])], axis=1) * speed[:, None]
    trans[1:, [0, 2]] = np.cumsum(step, axis=0)
    trans[:, [0, 2]] -= trans[:, [0, 2]].mean(axis=0)  # centre the path on the capture volume
    all_soles = rel[:, rig.prefixed(SOLE_PREFIX), 1].min(axis=1)
    trans[:, 1] = np.where(contact, lifted, floor - all_soles)
    _ballistic(trans[:, 1], floor - all_soles, ~contact, rate_hz)
    return trans


def _sole_heights(rel: np.ndarray, rig: _Rig, trans: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """``(T, 2)`` height of each foot's lowest sole point (right, left) above the floor."""
    sole = rig.prefixed(SOLE_PREFIX)
    low = [rel[:, [i for i in sole if rig.names[i].endswith(s)], 1].min(axis=1) for s in "rl"]
    return np.stack(low, axis=1) + trans[:, 1:2] - floor[:, None]


def _clear_swing(
    plan: Motion, values: np.ndarray, rel: np.ndarray, trans: np.ndarray, rig: _Rig, scale: float
) -> np.ndarray | None:
    """Flex the swing leg where its foot would scrape the floor; None when nothing to do.

    Normative curves on this model leave the swing foot up to ~3 cm low in late swing. One
    linearized step on hip and knee flexion (gradients by forward kinematics) lifts it to
    _SWING_CLEARANCE_M; the correction is smoothed so the curves stay smooth.
    """
    floor = plan.floor_m * scale
    heights = _sole_heights(rel, rig, trans, floor)
    swing = (plan.foot_weight == 0) & plan.contact[:, None]  # (T, 2)
    need = np.where(swing, np.maximum(_SWING_CLEARANCE_M - heights, 0.0), 0.0)
    if need.max() < 1e-3:
        return None
    out = values.copy()
    for col, side in enumerate("rl"):
        hits = need[:, col] > 0
        if not hits.any():
            continue
        joints = [COORDINATES.index(f"{j}_{side}") for j in ("knee_angle", "hip_flexion")]
        base = heights[:, col]
        gains = []
        for j in joints:  # metres of lift per degree
            probe = values.copy()
            probe[hits, j] += _PROBE_DEG
            lifted = _sole_heights(_forward(rig, probe[hits]), rig, trans[hits], floor[hits])
            gains.append((lifted[:, col] - base[hits]) / _PROBE_DEG)
        g = np.stack(gains, axis=1)  # (H, 2)
        step = need[hits, col, None] * g / np.maximum((g**2).sum(axis=1, keepdims=True), 1e-8)
        delta = np.zeros((values.shape[0], 2))
        delta[hits] = np.clip(step, -_MAX_LIFT_DEG, _MAX_LIFT_DEG)
        # Spread the correction over neighbouring frames; the peak is kept by the max().
        delta = np.sign(delta) * np.maximum(
            np.abs(delta), gaussian_filter1d(np.abs(delta), 5.0, axis=0) * 1.5
        )
        delta = gaussian_filter1d(delta, 4.0, axis=0)
        delta *= (1.0 - plan.foot_weight[:, col, None]) ** 3  # fades out as the foot loads
        out[:, joints] += delta
    return out


def synthesize_trial(
    motion: str,
    seed: int,
    noise_mm: float = 0.0,
    rate_hz: float = 60.0,
    duration_s: float | None = None,
) -> SyntheticTrial:
    """One library motion performed by the subject of ``seed``; bitwise reproducible.

    noise_mm: std of the Gaussian noise per axis per frame on the 19 model keypoints
    (midHip is then the mean of the noisy hips). duration_s None: the motion's default.
    """
    if not (np.isfinite(noise_mm) and noise_mm >= 0):
        raise MotionLibraryError(f"noise_mm must be a finite value >= 0, got {noise_mm}")
    subject = make_subject(seed)
    plan = generate_motion(motion, duration_s, rate_hz, seed)
    rig = _rig(subject)
    values = plan.coordinates.values.copy()
    tr = [COORDINATES.index(t) for t in TRANSLATIONS]
    values[:, tr] = 0.0
    rel = _forward(rig, values)
    trans = _ground(plan, rel, rig, subject.scale, rate_hz)
    if plan.spec.support is Support.FEET:
        cleared = _clear_swing(plan, values, rel, trans, rig, subject.scale)
        if cleared is not None:
            values = cleared
            rel = _forward(rig, values)
            trans = _ground(plan, rel, rig, subject.scale, rate_hz)
    values[:, tr] = trans
    pos = rel + trans[:, None, :]
    clean = pos[:, rig.index(KEYPOINT_MARKERS)]
    rng = motion_rng(motion, int(seed), _NOISE_STREAM)
    noisy = clean + rng.normal(0.0, noise_mm * 1e-3, clean.shape) if noise_mm > 0 else clean
    return SyntheticTrial(
        motion=motion,
        seed=int(seed),
        noise_mm=float(noise_mm),
        rate_hz=float(rate_hz),
        subject=subject,
        coordinates=Coordinates(COORDINATES, values, plan.coordinates.times),
        keypoints=_with_root(noisy, rate_hz),
        keypoints_clean=_with_root(clean, rate_hz),
        markers=MarkerTrajectories.from_array(
            ANATOMICAL_MARKERS, pos[:, rig.index(ANATOMICAL_MARKERS)], rate_hz
        ),
    )


def trial_from_coordinates(
    name: str, coordinates: Coordinates, seed: int, noise_mm: float = 0.0
) -> SyntheticTrial:
    """Recorded motion (e.g. marker-based mocap via pipeline.opensim.mocap) performed by the
    subject of ``seed``: every COORDINATES column as given, translations included (no
    grounding: the recording put the body where it was), keypoint noise as in
    :func:`synthesize_trial`. The rate is the coordinates' own."""
    if not (np.isfinite(noise_mm) and noise_mm >= 0):
        raise MotionLibraryError(f"noise_mm must be a finite value >= 0, got {noise_mm}")
    missing = [c for c in COORDINATES if c not in coordinates.names]
    if missing or coordinates.times.size < 2:
        raise MotionLibraryError(f"{name}: needs 2+ frames of every coordinate; lacks {missing}")
    values = coordinates.values[:, [coordinates.names.index(c) for c in COORDINATES]]
    rate_hz = float(1.0 / np.median(np.diff(coordinates.times)))
    subject = make_subject(seed)
    rig = _rig(subject)
    pos = _forward(rig, values)
    clean = pos[:, rig.index(KEYPOINT_MARKERS)]
    key = [int(seed), _NOISE_STREAM, *name.encode()]
    rng = np.random.default_rng(np.random.SeedSequence(key))
    noisy = clean + rng.normal(0.0, noise_mm * 1e-3, clean.shape) if noise_mm > 0 else clean
    return SyntheticTrial(
        motion=name,
        seed=int(seed),
        noise_mm=float(noise_mm),
        rate_hz=rate_hz,
        subject=subject,
        coordinates=Coordinates(COORDINATES, values, coordinates.times),
        keypoints=_with_root(noisy, rate_hz),
        keypoints_clean=_with_root(clean, rate_hz),
        markers=MarkerTrajectories.from_array(
            ANATOMICAL_MARKERS, pos[:, rig.index(ANATOMICAL_MARKERS)], rate_hz
        ),
    )


def _with_root(points: np.ndarray, rate_hz: float) -> MarkerTrajectories:
    """``(T, 19, 3)`` KEYPOINT_MARKERS -> the 20 KEYPOINTS, midHip the mean of the hips."""
    by_name = dict(zip(KEYPOINT_MARKERS, np.moveaxis(points, 1, 0), strict=True))
    by_name[ROOT] = 0.5 * (by_name[ROOT_PAIR[0]] + by_name[ROOT_PAIR[1]])
    return MarkerTrajectories.from_array(
        KEYPOINTS, np.stack([by_name[k] for k in KEYPOINTS], axis=1), rate_hz
    )


def render_markers(
    subject: Subject, coordinates: Coordinates, rate_hz: float
) -> MarkerTrajectories:
    """Anatomical markers then keypoints (midHip last) of ``subject`` at ``coordinates``.

    For checking a kinematics result against the truth model; coordinates need every name
    in pipeline.synthetic.motion_types.COORDINATES (deg / m).
    """
    missing = [c for c in COORDINATES if c not in coordinates.names]
    if missing:
        raise MotionLibraryError(f"coordinates lack {', '.join(missing)}")
    rig = _rig(subject)
    pos = _forward(rig, coordinates.values[:, [coordinates.names.index(c) for c in COORDINATES]])
    names = ANATOMICAL_MARKERS + KEYPOINT_MARKERS
    root = pos[:, rig.index(ROOT_PAIR)].mean(axis=1, keepdims=True)
    return MarkerTrajectories.from_array(
        names + (ROOT,), np.concatenate([pos[:, rig.index(names)], root], axis=1), rate_hz
    )


def write_trial(trial: SyntheticTrial, out_dir: Path | str) -> dict[str, Path]:
    """keypoints.trc, markers.trc (metres), truth.mot (degrees) and subject.json in out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = trial.subject
    meta = {
        "height_m": s.height_m,
        "mass_kg": s.mass_kg,
        "scale": s.scale,
        "seed": trial.seed,
        "motion": trial.motion,
        "in_distribution": MOTIONS[trial.motion].in_distribution,
        "noise_mm": trial.noise_mm,
        "rate_hz": trial.rate_hz,
        "n_frames": trial.markers.n_frames,
        "generator": GENERATOR_VERSION,
        "model": MODEL_NAME,
    }
    paths = {
        "keypoints": write_trc(out / "keypoints.trc", trial.keypoints),
        "markers": write_trc(out / "markers.trc", trial.markers),
        "truth": write_mot(out / "truth.mot", trial.coordinates, name=f"{trial.motion} truth"),
    }
    paths["subject"] = write_json_atomic(out / "subject.json", meta)
    return paths
