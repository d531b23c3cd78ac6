"""Procedural motions: smooth, coordinated, physiologically bounded random joint trajectories.

The library (pipeline.synthetic.motions) covers a dozen named activities; this generator fills
the space between them. Each clip draws a few smooth latent signals (cubic splines through random
knots, spaced 0.35-1.5 s apart, so movements range from slow to brisk) and mixes them into every
joint, with left/right loadings either in phase (squat-like) or in anti-phase (gait-like), plus a
smaller independent part per joint. A joint's value is its range squashed through tanh, so it
stays inside physiological limits without kinks. The pelvis takes any orientation: upright with
turning, lying (supine, prone, on a side), inverted, or tumbling through random orientations.

Pelvis translation is left at zero: the enhancer's inputs and outputs are root-centred.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from pipeline.errors import MotionLibraryError
from pipeline.synthetic.motion_types import COORDINATES, NEUTRAL_DEG
from pipeline.trajectories import Coordinates

#: Physiological ranges (degrees, pipeline.synthetic.motion_types sign conventions) and the
#: rest value.
LIMITS_DEG: Final[dict[str, tuple[float, float, float]]] = {
    "hip_flexion": (-25.0, 120.0, 0.0),
    "hip_adduction": (-40.0, 25.0, -3.0),
    "hip_rotation": (-40.0, 40.0, 0.0),
    "knee_angle": (0.0, 140.0, 5.0),
    "ankle_angle": (-45.0, 30.0, 0.0),
    "subtalar_angle": (-20.0, 20.0, 0.0),
    "mtp_angle": (-30.0, 30.0, 0.0),
    "L5_S1_Flex_Ext": (-60.0, 25.0, 0.0),
    "L5_S1_Lat_Bending": (-30.0, 30.0, 0.0),
    "L5_S1_axial_rotation": (-35.0, 35.0, 0.0),
    "neck_flexion": (-28.0, 28.0, 0.0),
    "neck_bending": (-30.0, 30.0, 0.0),
    "neck_rotation": (-45.0, 45.0, 0.0),
    "arm_flex": (-50.0, 165.0, 0.0),
    "arm_add": (-150.0, 15.0, -8.0),
    "arm_rot": (-70.0, 70.0, 0.0),
    "elbow_flex": (0.0, 145.0, 15.0),
    "pro_sup": (0.0, 120.0, 90.0),
    "wrist_flex": (-70.0, 70.0, 0.0),
    "wrist_dev": (-25.0, 30.0, 0.0),
}
ORIENTATIONS: Final[tuple[str, ...]] = ("upright", "lying", "inverted", "tumbling")
_PELVIS: Final[tuple[str, ...]] = ("pelvis_tilt", "pelvis_list", "pelvis_rotation")


@dataclass(frozen=True)
class ProceduralConfig:
    duration_s: float = 10.0
    rate_hz: float = 60.0
    #: Spacing of the latent splines' knots: the clip's tempo, drawn per clip (s).
    knot_spacing_s: tuple[float, float] = (0.35, 1.5)
    n_latent: int = 6
    #: Probability of each pelvis orientation mode, in ORIENTATIONS order.
    orientation_weights: tuple[float, float, float, float] = (0.55, 0.2, 0.1, 0.15)
    #: Turning speed while upright, deg/s (a smooth random yaw rate in +-this).
    max_turn_deg_s: float = 90.0


def _smooth_noise(t: np.ndarray, spacing_s: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``(T, n)`` smooth signals, unit-ish std: cubic splines through N(0, 1) knots."""
    n_knots = max(int(np.ceil(t[-1] / spacing_s)) + 3, 4)
    knot_t = np.linspace(t[0] - spacing_s, t[-1] + spacing_s, n_knots)
    return CubicSpline(knot_t, rng.standard_normal((n_knots, n)), axis=0)(t)


def _squash(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Any real -> (lo, hi), smooth and monotone."""
    return lo + (hi - lo) * 0.5 * (1.0 + np.tanh(a))


def _rest_activation(lo: float, hi: float, rest: float) -> float:
    x = np.clip(2.0 * (rest - lo) / (hi - lo) - 1.0, -0.95, 0.95)
    return float(np.arctanh(x))


def _joints(
    t: np.ndarray, cfg: ProceduralConfig, rng: np.random.Generator
) -> dict[str, np.ndarray]:
    spacing = float(rng.uniform(*cfg.knot_spacing_s))
    latent = _smooth_noise(t, spacing, cfg.n_latent, rng)
    own = _smooth_noise(t, spacing * rng.uniform(0.7, 1.0), 2 * len(LIMITS_DEG), rng)
    vigour = float(rng.uniform(0.3, 1.4))  # calm to vigorous
    # each latent drives a random subset of joints; bilateral joints in or out of phase
    phase = rng.choice([-1.0, 1.0], size=cfg.n_latent)
    out: dict[str, np.ndarray] = {}
    for j, (stem, (lo, hi, rest)) in enumerate(LIMITS_DEG.items()):
        loads = rng.normal(0.0, 1.0, cfg.n_latent) * (rng.random(cfg.n_latent) < 0.5)
        base = _rest_activation(lo, hi, rest) + rng.normal(0.0, 0.4)
        names = [f"{stem}_r", f"{stem}_l"] if f"{stem}_r" in COORDINATES else [stem]
        for side, name in enumerate(names):
            sign = phase if side == 1 else np.ones(cfg.n_latent)
            drive = latent @ (loads * sign) / np.sqrt(max(np.count_nonzero(loads), 1))
            a = base + vigour * (0.8 * drive + 0.6 * own[:, 2 * j + side])
            out[name] = _squash(a, lo, hi)
    return out


def _pelvis(t: np.ndarray, cfg: ProceduralConfig, rng: np.random.Generator) -> np.ndarray:
    """``(T, 3)`` pelvis tilt, list, rotation (degrees, the model's body-fixed Z-X-Y)."""
    mode = ORIENTATIONS[rng.choice(len(ORIENTATIONS), p=np.asarray(cfg.orientation_weights))]
    wobble = _smooth_noise(t, float(rng.uniform(0.5, 2.0)), 3, rng) * [12.0, 8.0, 10.0]
    local = Rotation.from_euler("ZXY", wobble, degrees=True)
    if mode == "tumbling":
        n_keys = max(int(t[-1] / rng.uniform(1.0, 3.0)) + 2, 2)
        keys = Rotation.random(n_keys, random_state=rng)
        body = Slerp(np.linspace(t[0], t[-1], n_keys), keys)(t) * local
    else:
        if mode == "upright":
            base = Rotation.identity()
        elif mode == "inverted":
            base = Rotation.from_euler("z", 180.0, degrees=True)
        else:  # supine, prone, or on either side
            base = Rotation.from_euler(
                *[("z", 90.0), ("z", -90.0), ("x", 90.0), ("x", -90.0)][rng.integers(4)],
                degrees=True,
            )
        yaw_rate = _smooth_noise(t, 1.5, 1, rng)[:, 0] * cfg.max_turn_deg_s / 2
        yaw = rng.uniform(0, 360) + np.cumsum(yaw_rate) / cfg.rate_hz
        if mode != "upright":
            yaw = yaw * 0.3  # lying or inverted people turn slowly
        body = Rotation.from_euler("y", yaw[:, None], degrees=True) * base * local
    zxy = body.as_euler("ZXY", degrees=True)
    zxy[:, 0] = np.unwrap(zxy[:, 0], period=360.0)
    zxy[:, 2] = np.unwrap(zxy[:, 2], period=360.0)
    return zxy


def procedural_motion(seed: int, config: ProceduralConfig | None = None) -> Coordinates:
    """One clip: every COORDINATES column over ``duration_s`` at ``rate_hz`` (deg / m)."""
    cfg = config or ProceduralConfig()
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise MotionLibraryError(f"seed must be a non-negative integer, got {seed!r}")
    n = int(round(cfg.duration_s * cfg.rate_hz)) + 1
    if n < 2:
        raise MotionLibraryError(f"need at least 2 frames, got duration_s={cfg.duration_s}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x9E0C]))
    t = np.arange(n) / cfg.rate_hz
    q = {name: np.full(n, NEUTRAL_DEG.get(name, 0.0)) for name in COORDINATES}
    q.update(_joints(t, cfg, rng))
    for name, column in zip(_PELVIS, _pelvis(t, cfg, rng).T, strict=True):
        q[name] = column
    q["pelvis_ty"] = np.full(n, 0.95)
    return Coordinates(COORDINATES, np.stack([q[c] for c in COORDINATES], axis=1), t)
