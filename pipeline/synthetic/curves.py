"""Shaping a motion: the draft a builder fills in, and the smooth curve primitives it uses
(smooth steps and bumps, periodic splines through gait key points, monotone key frames)."""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from pipeline.synthetic.motion_types import COORDINATES, NEUTRAL_DEG


class Draft:
    """A motion while it is being built: local coordinate curves plus its support plan."""

    def __init__(self, duration_s: float, rate_hz: float, rng: np.random.Generator) -> None:
        self.duration_s, self.rate_hz, self.rng = duration_s, rate_hz, rng
        self.t = np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz
        self.q = {n: np.full(self.t.shape, NEUTRAL_DEG.get(n, 0.0)) for n in COORDINATES}
        self.heading = np.zeros_like(self.t)
        self.local_xz = np.zeros((self.t.size, 2))  # prescribed path, heading frame (fwd, right)
        self.foot_weight = np.full((self.t.size, 2), 0.5)
        self.floor = np.zeros_like(self.t)
        self.flight_speed = np.full(self.t.shape, np.nan)

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def add(self, name: str, values: np.ndarray | float) -> None:
        self.q[name] = self.q[name] + values

    def both(self, stem: str, values: np.ndarray | float) -> None:
        self.add(f"{stem}_r", values)
        self.add(f"{stem}_l", values)


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C2 ramp 0 -> 1 over x in [0, 1] (quintic smootherstep)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def bump(t: np.ndarray, start: float, rise: float, hold: float, fall: float) -> np.ndarray:
    """0 -> 1 -> 0 profile: smooth rise from ``start``, a hold, a smooth fall. Shape of t."""
    up = smoothstep((t - start) / rise)
    down = smoothstep((t - start - rise - hold) / fall)
    return up - down


def periodic(
    knots: tuple[tuple[float, float], ...],
    phase: np.ndarray,
    toe_off_pct: float = 60.0,
    nominal_toe_off_pct: float = 60.0,
) -> np.ndarray:
    """Periodic cubic spline through (% cycle, value) knots, evaluated at ``phase`` (cycles).

    Knots are given for a nominal toe-off; they are moved piecewise-linearly so stance and
    swing stretch to the actual toe-off (the spline itself stays smooth).
    """
    pct = np.array([k[0] for k in knots] + [100.0])
    ratio_stance = toe_off_pct / nominal_toe_off_pct
    ratio_swing = (100.0 - toe_off_pct) / (100.0 - nominal_toe_off_pct)
    pct = np.where(
        pct <= nominal_toe_off_pct,
        pct * ratio_stance,
        toe_off_pct + (pct - nominal_toe_off_pct) * ratio_swing,
    )
    values = np.array([k[1] for k in knots] + [knots[0][1]])
    return CubicSpline(pct, values, bc_type="periodic")(np.mod(phase, 1.0) * 100.0)


def keyframes(t: np.ndarray, times: list[float], values: list[float]) -> np.ndarray:
    """Monotone (PCHIP, no overshoot) interpolation through key frames; flat outside them."""
    return PchipInterpolator(times, values)(np.clip(t, times[0], times[-1]))
