"""Synthetic motion library: joint-angle trajectories for the Pose2Sim "simple" model.

Every motion is built from smooth, coordinated curves: periodic splines through normative gait
key points (Perry & Burnfield 2010; Winter 2009; Novacheck 1998 for running), smooth-step
bumps, and monotone key frames. No random noise passes for motion: a seed only varies the
parameters (speed, cadence, depth, amplitudes, phase, order of movements) inside realistic
ranges, deterministically.

The model's sign conventions, checked by forward kinematics (both sides mirrored):
hip_flexion/knee_angle/elbow_flex + flexion; ankle_angle + dorsiflexion; hip_adduction +
adduction; hip_rotation/arm_rot + internal; subtalar + inversion; mtp + toes down;
arm_flex + flexion; arm_add - abduction (0 = arm at the side); pro_sup 0 = supinated, 90 =
thumb forward; pelvis_tilt + posterior (trunk back); pelvis_list + right side down;
pelvis_rotation, L5_S1_axial_rotation, neck_rotation + turn left; L5_S1_Flex_Ext and
neck_flexion + extension; L5_S1_Lat_Bending + bend right. Forward is +X, up +Y, right +Z.

Ground contact is not solved here: a Motion carries its support plan, and
pipeline.synthetic.trials sets pelvis_tx/ty/tz on the subject's model so the feet stay planted
without sliding (ballistic in flight) or the lying body rests on the floor.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation

from pipeline.errors import MotionLibraryError
from pipeline.trajectories import Coordinates

#: Every coordinate of Model_Pose2Sim_simple.osim, in the model's order.
COORDINATES: Final[tuple[str, ...]] = (
    "pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty", "pelvis_tz",
    "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r",
    "subtalar_angle_r", "mtp_angle_r",
    "hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_l", "ankle_angle_l",
    "subtalar_angle_l", "mtp_angle_l",
    "L5_S1_Flex_Ext", "L5_S1_Lat_Bending", "L5_S1_axial_rotation",
    "neck_flexion", "neck_bending", "neck_rotation",
    "arm_flex_r", "arm_add_r", "arm_rot_r", "elbow_flex_r", "pro_sup_r", "wrist_flex_r",
    "wrist_dev_r",
    "arm_flex_l", "arm_add_l", "arm_rot_l", "elbow_flex_l", "pro_sup_l", "wrist_flex_l",
    "wrist_dev_l",
)  # fmt: skip
TRANSLATIONS: Final[tuple[str, ...]] = ("pelvis_tx", "pelvis_ty", "pelvis_tz")
#: Coordinates that are not 0 in the neutral pose: forearms thumb-forward (the model default).
NEUTRAL_DEG: Final[dict[str, float]] = {"pro_sup_r": 90.0, "pro_sup_l": 90.0}
#: Coordinates the library may drive past the generic model's range (the model does not clamp
#: them): lying and rolling need the pelvis beyond +-90 deg, turning motions accumulate
#: pelvis_rotation, long walks leave the +-5 m pelvis_tx range, arm raises pass 90 deg.
EXCEEDS_MODEL_RANGE: Final[tuple[str, ...]] = (
    "pelvis_tilt",
    "pelvis_rotation",
    "pelvis_tx",
    "pelvis_tz",
    "arm_flex_r",
    "arm_flex_l",
)
GRAVITY_MPS2: Final[float] = 9.80665


class Support(StrEnum):
    """How pipeline.synthetic.trials places a motion on the floor."""

    FEET = "feet"  # stance feet planted without slip; ballistic flight where contact is False
    BODY = "body"  # lying: the lowest body point on the floor; horizontal path prescribed


@dataclass(frozen=True)
class MotionSpec:
    name: str
    in_distribution: bool
    default_duration_s: float
    support: Support
    description: str


@dataclass(frozen=True)
class Motion:
    """A motion before it is put on the floor.

    coordinates: ``(T, C)`` over COORDINATES, degrees; pelvis_ty is 0, and pelvis_tx/tz hold
    the prescribed path for Support.BODY motions (0 for Support.FEET), in metres for the
    generic (scale 1) model. foot_weight: ``(T, 2)`` share of the body weight on the right
    and left foot (0 in swing, both 0 in flight, ramps across double support).
    heading_deg, floor_m, flight_speed_mps: ``(T,)``; floor_m is the floor height under the
    feet while in contact (a box for drop_jump); flight_speed_mps is the forward speed during
    a flight, NaN to carry the stance speed over.
    """

    spec: MotionSpec
    coordinates: Coordinates
    heading_deg: np.ndarray
    foot_weight: np.ndarray
    floor_m: np.ndarray
    flight_speed_mps: np.ndarray

    @property
    def contact(self) -> np.ndarray:
        """``(T,)`` True where at least one foot is on the floor."""
        return self.foot_weight.sum(axis=1) > 0


class _Draft:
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


# --- curve primitives -------------------------------------------------------------------------


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """C2 ramp 0 -> 1 over x in [0, 1] (quintic smootherstep)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


def _bump(t: np.ndarray, start: float, rise: float, hold: float, fall: float) -> np.ndarray:
    """0 -> 1 -> 0 profile: smooth rise from ``start``, a hold, a smooth fall. Shape of t."""
    up = _smoothstep((t - start) / rise)
    down = _smoothstep((t - start - rise - hold) / fall)
    return up - down


def _periodic(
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


def _keyframes(t: np.ndarray, times: list[float], values: list[float]) -> np.ndarray:
    """Monotone (PCHIP, no overshoot) interpolation through key frames; flat outside them."""
    return PchipInterpolator(times, values)(np.clip(t, times[0], times[-1]))


# --- gait -------------------------------------------------------------------------------------

# Normative curves, % gait cycle from ipsilateral heel strike; degrees, model signs.
_WALK_TOE_OFF = 60.0
_WALK: Final[dict[str, tuple[tuple[float, float], ...]]] = {
    "hip_flexion": ((0, 27), (12, 24), (30, 8), (50, -10), (58, -7), (70, 14), (80, 28), (87, 33),
                    (95, 30)),
    "knee_angle": ((0, 4), (14, 17), (36, 5), (48, 9), (60, 38), (73, 61), (80, 52), (85, 40),
                   (90, 24), (95, 9)),
    "ankle_angle": ((0, 0), (8, -6), (28, 5), (48, 11), (62, -17), (72, -4), (80, 5), (90, 5),
                    (96, 1)),
    "hip_adduction": ((0, 2), (16, 8), (40, 4), (60, -6), (75, -4), (92, 1)),
    "hip_rotation": ((0, 3), (20, 5), (50, -3), (65, -6), (85, 1)),
    "subtalar_angle": ((0, 3), (12, -4), (40, -2), (58, 5), (75, 3)),
    "mtp_angle": ((0, 0), (40, -4), (55, -22), (62, -14), (72, -2), (86, 0)),
}  # fmt: skip
_RUN_TOE_OFF = 38.0
_RUN: Final[dict[str, tuple[tuple[float, float], ...]]] = {
    "hip_flexion": ((0, 32), (15, 22), (38, -8), (50, 2), (65, 25), (82, 43), (95, 37)),
    "knee_angle": ((0, 18), (14, 40), (38, 16), (52, 55), (70, 100), (86, 55), (96, 22)),
    "ankle_angle": ((0, 4), (14, 18), (38, -22), (50, -15), (70, -2), (88, 6)),
    "hip_adduction": ((0, 3), (15, 9), (38, 0), (60, -5), (85, 1)),
    "hip_rotation": ((0, 2), (20, 4), (45, -4), (70, -3), (90, 1)),
    "subtalar_angle": ((0, 2), (10, -6), (38, 2), (60, 3), (85, 2)),
    "mtp_angle": ((0, 0), (28, -12), (38, -20), (48, -4), (60, 0)),
}
# Pelvic obliquity shape: the swing side drops in early single support.
_LIST_SHAPE = ((0, 0.0), (17, -1.0), (50, 0.0), (67, 1.0))


def _gait(d: _Draft, run: bool, stride_hz: np.ndarray, speed_mps: float, phase0: float) -> None:
    """Legs, pelvis, trunk and arm swing of walking or running; fills d.q and the contact plan."""
    table, nominal = (_RUN, _RUN_TOE_OFF) if run else (_WALK, _WALK_TOE_OFF)
    if run:
        toe_off = 100.0 * (d.u(0.34, 0.40) - 0.02 * (speed_mps - 3.2))
        gains = {
            "hip_flexion": (speed_mps / 3.2) ** 0.5 * d.u(0.92, 1.08),
            "knee_angle": (speed_mps / 3.2) ** 0.3 * d.u(0.9, 1.05),
        }
    else:
        toe_off = 100.0 * (0.62 - 0.03 * (speed_mps - 1.0) + d.u(-0.01, 0.01))
        gains = {
            "hip_flexion": (speed_mps / 1.3) ** 0.4 * d.u(0.92, 1.08),
            "knee_angle": d.u(0.9, 1.08),
        }
    gains["ankle_angle"] = d.u(0.85, 1.15)
    for name in ("hip_adduction", "hip_rotation", "subtalar_angle", "mtp_angle"):
        gains[name] = d.u(0.7, 1.3)
    steps = np.concatenate(([0.0], np.cumsum(stride_hz[:-1]))) / d.rate_hz
    phase = phase0 + steps
    for side, offset in (("r", 0.0), ("l", 0.5)):
        for name, knots in table.items():
            curve = _periodic(knots, phase - offset, toe_off, nominal)
            mean = float(np.mean([k[1] for k in knots])) if name == "hip_flexion" else 0.0
            d.q[f"{name}_{side}"] = mean + gains[name] * (curve - mean)
    # Weight moves from the trailing to the leading foot across double support; running has
    # none, so both weights are 0 between one toe-off and the other foot's strike (flight).
    to = toe_off / 100.0
    ramp = max(to - 0.5, 0.02)
    for col, offset in ((0, 0.0), (1, 0.5)):
        s = np.mod(phase - offset, 1.0)
        up, down = _smoothstep(s / ramp), _smoothstep((s - to + ramp) / ramp)
        d.foot_weight[:, col] = np.where(s < to, up * (1.0 - down), 0.0)

    tau = 2.0 * np.pi * phase
    # Normative hip angles are thigh-to-pelvis with the pelvis tilted ~10 deg forward; that
    # tilt is what makes the thigh swing symmetrically about the vertical (equal leg lengths
    # in double support). The lumbar spine extends to hold the trunk at its lean.
    tilt0, lean = (-d.u(10, 16), d.u(6, 12)) if run else (-d.u(6, 12), d.u(1, 5))
    list_curve = (d.u(4, 7) if run else d.u(2.5, 4.5)) * _periodic(_LIST_SHAPE, phase)
    rot = (d.u(6, 10) if run else d.u(3, 6)) * np.cos(tau)
    axial = -d.u(1.4, 1.9) * rot  # thorax counter-rotates against the pelvis
    d.add("pelvis_tilt", tilt0 - d.u(1.0, 2.0) * np.cos(2.0 * tau - 1.2))
    d.add("pelvis_list", list_curve)
    d.add("pelvis_rotation", rot)
    d.add("L5_S1_Flex_Ext", -lean - tilt0 + 1.0 * np.cos(2.0 * tau))
    d.add("L5_S1_Lat_Bending", -0.7 * list_curve)
    d.add("L5_S1_axial_rotation", axial)
    d.add("neck_rotation", -0.8 * (rot + axial))  # keep the gaze on the path
    d.add("neck_flexion", 0.6 * lean)
    lag = d.u(0.02, 0.08)
    if run:
        arm_mean, arm_amp = d.u(-12, -4), d.u(25, 38)
        elbow_mean, elbow_amp = d.u(80, 100), d.u(8, 15)
    else:
        arm_mean, arm_amp = d.u(-4, 4), d.u(10, 18) * (speed_mps / 1.3) ** 0.5
        elbow_mean, elbow_amp = d.u(15, 30), d.u(4, 10)
    abduction, pro_sup = d.u(5, 10), d.u(75, 90)
    for side, offset in (("r", 0.0), ("l", 0.5)):
        swing = np.cos(2.0 * np.pi * (phase - offset - lag))  # arm back at ipsilateral strike
        d.add(f"arm_flex_{side}", arm_mean - arm_amp * swing)
        d.add(f"elbow_flex_{side}", elbow_mean - elbow_amp * swing)
        d.add(f"arm_add_{side}", -abduction)
        d.q[f"pro_sup_{side}"] = np.full_like(d.t, pro_sup)


def _walk_speed(d: _Draft) -> tuple[float, float]:
    """Walking speed (m/s) and stride frequency (Hz) from a step length that grows with speed."""
    speed = d.u(1.05, 1.55)
    step_m = (0.40 + 0.24 * speed) * d.u(0.96, 1.04)
    return speed, speed / (2.0 * step_m)


def _walk(d: _Draft) -> None:
    d.heading[:] = d.u(-10, 10)
    speed, stride_hz = _walk_speed(d)
    _gait(d, False, np.full_like(d.t, stride_hz), speed, d.u(0, 1))


def _run(d: _Draft) -> None:
    d.heading[:] = d.u(-10, 10)
    speed = d.u(2.6, 4.0)
    cadence_spm = d.u(160, 180) + 5.0 * (speed - 3.2)
    _gait(d, True, np.full_like(d.t, cadence_spm / 120.0), speed, d.u(0.0, 0.1))


def _walk_circle(d: _Draft) -> None:
    speed, stride_hz = _walk_speed(d)
    radius_m, turn = d.u(1.5, 3.0), float(d.rng.choice([-1.0, 1.0]))
    d.heading[:] = d.u(-10, 10) + turn * np.rad2deg(speed / radius_m) * d.t
    _gait(d, False, np.full_like(d.t, stride_hz), speed, d.u(0, 1))
    d.add("pelvis_list", -turn * d.u(1, 3))  # lean into the circle
    d.add("L5_S1_Lat_Bending", -turn * d.u(2, 4))


def _change_direction(d: _Draft) -> None:
    speed, stride_hz = _walk_speed(d)
    turn = float(d.rng.choice([-1.0, 1.0])) * d.u(85, 95)
    cut_s, turn_s = d.u(0.40, 0.55) * d.duration_s, d.u(0.5, 0.8)
    d.heading[:] = d.u(-10, 10) + turn * _smoothstep((d.t - cut_s) / turn_s)
    around = _bump(d.t, cut_s - 0.4, 0.4, 0.2 * turn_s, turn_s)
    _gait(d, False, stride_hz * (1.0 - 0.12 * around), speed, d.u(0, 1))
    side = np.sign(turn)
    d.add("L5_S1_axial_rotation", side * d.u(10, 18) * around)  # trunk leads the pelvis
    d.add("neck_rotation", side * d.u(10, 20) * around)  # and the head leads the trunk
    d.add("L5_S1_Lat_Bending", -side * d.u(4, 8) * around)
    d.add("pelvis_list", -side * d.u(1, 3) * around)
    d.both("knee_angle", d.u(5, 10) * around)  # crouch into the cut
    d.both("hip_flexion", d.u(3, 8) * around)


# --- standing tasks ---------------------------------------------------------------------------


def _stand(d: _Draft, abduction_deg: tuple[float, float] = (3, 8), toe_out: bool = True) -> None:
    """Relaxed upright stance: soft knees, forearms thumb-forward, arms a little abducted.

    toe_out False for deep flexion tasks: hip rotation held while the hip flexes would spin
    the planted foot about the vertical.
    """
    d.heading[:] = d.u(-10, 10)
    d.add("pelvis_tilt", d.u(-2, 2))
    for side in "rl":
        d.add(f"knee_angle_{side}", d.u(2, 5))
        d.add(f"hip_flexion_{side}", d.u(0, 2))
        d.add(f"ankle_angle_{side}", d.u(0, 2))
        d.add(f"hip_rotation_{side}", -d.u(0, 6) if toe_out else 0.0)  # slight toe-out
        d.add(f"arm_add_{side}", -d.u(*abduction_deg))
        d.add(f"elbow_flex_{side}", d.u(5, 12))
        d.q[f"pro_sup_{side}"] = np.full_like(d.t, d.u(80, 90))


def _static(d: _Draft) -> None:
    _stand(d, abduction_deg=(8, 14))  # arms off the trunk so arm markers stay distinct
    ap = d.u(0.2, 0.5) * np.sin(2 * np.pi * d.u(0.15, 0.35) * d.t + d.u(0, 2 * np.pi))
    ml = d.u(0.1, 0.3) * np.sin(2 * np.pi * d.u(0.15, 0.35) * d.t + d.u(0, 2 * np.pi))
    d.both("ankle_angle", ap)  # ankle-strategy sway, hips counter a little
    d.both("hip_flexion", -0.4 * ap)
    d.add("pelvis_list", ml)
    d.add("hip_adduction_r", -ml)
    d.add("hip_adduction_l", ml)


def _squat(d: _Draft) -> None:
    _stand(d, toe_out=False)
    rep_s = min(d.u(2.2, 3.0), 0.85 * d.duration_s)
    reps = max(1, int((d.duration_s - 0.6) // rep_s))
    start = 0.5 * (d.duration_s - reps * rep_s)
    depth = sum(
        _bump(d.t, start + i * rep_s, 0.42 * rep_s, 0.08 * rep_s, 0.42 * rep_s) for i in range(reps)
    )
    knee, ankle, tilt, lumbar = d.u(95, 118), d.u(22, 32), d.u(12, 25), d.u(5, 15)
    # Foot flat: shank inclination = ankle dorsiflexion, thigh-to-ground = knee - ankle,
    # hip = thigh-to-ground + anterior pelvic tilt; so the segments stay coupled at any depth.
    d.both("knee_angle", depth * knee)
    d.both("ankle_angle", depth * ankle)
    d.both("hip_flexion", depth * (knee - ankle + tilt))
    d.both("hip_adduction", -depth * d.u(2, 6))  # knees out over the toes
    d.add("pelvis_tilt", -depth * tilt)
    d.add("L5_S1_Flex_Ext", -depth * lumbar)
    d.add("neck_flexion", 0.5 * depth * (tilt + lumbar))
    d.both("arm_flex", depth * d.u(40, 80))  # arms forward to balance
    d.both("elbow_flex", depth * d.u(0, 15))


def _sit_to_stand(d: _Draft) -> None:
    _stand(d, toe_out=False)
    f = d.t / d.duration_s
    seat = (
        1.0 - _smoothstep((f - d.u(0.20, 0.24)) / 0.17) + _smoothstep((f - d.u(0.64, 0.68)) / 0.20)
    )
    lean = _bump(f, 0.10, 0.13, 0.02, 0.20) + _bump(f, 0.56, 0.12, 0.05, 0.22)
    thigh_seated, ankle_seated, tilt_seated = d.u(85, 95), d.u(5, 15), d.u(4, 10)
    anterior = lean * d.u(20, 32) - seat * tilt_seated  # anterior pelvic tilt, deg
    thigh = seat * thigh_seated  # thigh angle to the vertical
    ankle = seat * ankle_seated + lean * d.u(4, 8)
    d.both("ankle_angle", ankle)
    d.both("knee_angle", thigh + ankle)
    d.both("hip_flexion", thigh + anterior)
    d.add("pelvis_tilt", -anterior)
    d.add("L5_S1_Flex_Ext", -lean * d.u(5, 15))
    d.both("arm_flex", lean * d.u(15, 35))


def _drop_jump(d: _Draft) -> None:
    _stand(d, toe_out=False)
    box_m, jump_m = d.u(0.25, 0.40), d.u(0.18, 0.35)
    # The pelvis falls less than the box height: the legs reach down (ankles plantarflexed).
    drop_s = np.sqrt(2 * (box_m - 0.06) / GRAVITY_MPS2)
    air_s = 2 * np.sqrt(2 * jump_m / GRAVITY_MPS2)
    leave = d.u(0.6, 0.9) + d.u(0.25, 0.35)  # quiet standing, then stepping off the box
    land = leave + drop_s
    deep = land + d.u(0.15, 0.22)
    takeoff = deep + d.u(0.18, 0.25)
    land2 = takeoff + air_s
    deep2 = land2 + d.u(0.18, 0.25)
    times = [0.0, leave - 0.3, leave, leave + 0.5 * drop_s, land, deep, takeoff,
             takeoff + 0.5 * air_s, land2, deep2, deep2 + 0.7]  # fmt: skip
    # At both deepest points the heels are down: hip = knee - ankle + anterior tilt (squat).
    knee, ankle, tilt = d.u(65, 95), d.u(24, 32), d.u(10, 20)
    knee2, ankle2, tilt2 = d.u(40, 60), d.u(18, 26), d.u(8, 15)
    frames = {  # key-frame values, degrees, at ``times``
        "knee_angle": [0, 0, 12, 15, 20, knee, 8, 15, 20, knee2, 0],
        "hip_flexion": [0, 0, 15, 20, 22, knee - ankle + tilt, 2, 15, 22,
                        knee2 - ankle2 + tilt2, 0],
        "ankle_angle": [0, 0, -5, -25, -20, ankle, -28, -20, -18, ankle2, 0],
        "pelvis_tilt": [0, 0, -5, -3, -5, -tilt, 0, -2, -5, -tilt2, 0],
        "L5_S1_Flex_Ext": [0, 0, -5, -3, -5, -d.u(10, 20), 3, 0, -5, -10, 0],
        "arm_flex": [0, 0, -20, 25, 20, -d.u(25, 40), d.u(80, 110), 90, 40, 20, 0],
        "elbow_flex": [0, 0, 20, 30, 25, 15, 10, 20, 30, 25, 0],
    }  # fmt: skip
    for name, values in frames.items():
        curve = _keyframes(d.t, times, values)
        if name.startswith(("pelvis", "L5")):
            d.add(name, curve)
        else:
            d.both(name, curve)
    drop, air = (d.t > leave) & (d.t < land), (d.t > takeoff) & (d.t < land2)
    d.foot_weight[drop | air] = 0.0
    d.floor = np.where(d.t <= leave, box_m, 0.0)  # the feet clear the box edge on stepping off
    d.flight_speed[drop] = d.u(0.5, 0.9)
    d.flight_speed[air] = d.u(0.0, 0.2)


def _sequence(
    d: _Draft, moves: dict[str, dict[str, tuple[float, float]]], move_s: tuple[float, float]
) -> None:
    """Movements from a repertoire, in a seeded order, each a smooth bump of seeded size."""
    order = [str(m) for m in d.rng.permutation(sorted(moves))]
    start, i = d.u(0.3, 0.6), 0
    while True:
        length = d.u(*move_s)
        if start + length > d.duration_s and i > 0:
            return
        length = min(length, d.duration_s - start)
        if length < 0.5:  # too short a clip for another movement
            return
        bump = _bump(d.t, start, 0.4 * length, 0.12 * length, 0.4 * length)
        for name, (lo, hi) in moves[order[i % len(order)]].items():
            if name.endswith("_b"):
                d.both(name[:-2], bump * d.u(lo, hi))
            else:
                d.add(name, bump * d.u(lo, hi))
        start, i = start + length + d.u(0.1, 0.4), i + 1


_ARM_MOVES: Final = {
    "flex_both": {"arm_flex_b": (120, 155), "L5_S1_Flex_Ext": (2, 6)},
    "abd_both": {"arm_add_b": (-105, -80), "arm_rot_b": (-40, -20)},
    "flex_r": {"arm_flex_r": (120, 155)},
    "flex_l": {"arm_flex_l": (120, 155)},
    "abd_r": {"arm_add_r": (-105, -80), "arm_rot_r": (-40, -20)},
    "abd_l": {"arm_add_l": (-105, -80), "arm_rot_l": (-40, -20)},
    "scaption_both": {"arm_flex_b": (85, 115), "arm_add_b": (-45, -30)},
}


def _arm_raise(d: _Draft) -> None:
    _stand(d)
    _sequence(d, _ARM_MOVES, (2.4, 3.2))


# --- lying ------------------------------------------------------------------------------------


def _lie(d: _Draft, prone: bool) -> None:
    """Lying flat on the back (or face down): pelvis and trunk horizontal, limbs relaxed."""
    d.heading[:] = d.u(-10, 10)
    # +-90 deg puts the pelvis flat; supine the head end rests a little higher (the scapulae
    # sit deeper than the buttocks).
    d.add("pelvis_tilt", -90.0 + d.u(-3, 3) if prone else 90.0 - d.u(1, 4))
    d.add("pelvis_rotation", d.u(-3, 3))
    for side in "rl":
        d.add(f"knee_angle_{side}", d.u(3, 8))
        d.add(f"hip_flexion_{side}", -d.u(0, 4) if prone else d.u(2, 6))  # legs on the floor
        d.add(f"ankle_angle_{side}", -d.u(40, 55) if prone else -d.u(20, 30))  # feet relaxed
        d.add(f"hip_rotation_{side}", -d.u(5, 15))  # legs roll out
        # Arms alongside the trunk, the hands resting on the floor.
        d.add(f"arm_flex_{side}", -d.u(0, 4) if prone else -d.u(3, 7))
        d.add(f"arm_add_{side}", -d.u(10, 20))
        d.add(f"elbow_flex_{side}", d.u(0, 6) if prone else d.u(10, 20))
    if prone:
        d.add("neck_rotation", float(d.rng.choice([-1.0, 1.0])) * d.u(30, 40))  # cheek down


_SUPINE_MOVES: Final = {
    "leg_raise_r": {"hip_flexion_r": (45, 70), "ankle_angle_r": (15, 25)},
    "leg_raise_l": {"hip_flexion_l": (45, 70), "ankle_angle_l": (15, 25)},
    "knee_to_chest_r": {"hip_flexion_r": (95, 115), "knee_angle_r": (100, 125),
                        "pelvis_tilt": (4, 10)},
    "knee_to_chest_l": {"hip_flexion_l": (95, 115), "knee_angle_l": (100, 125),
                        "pelvis_tilt": (4, 10)},
    "arms_to_ceiling": {"arm_flex_b": (95, 115)},
    "snow_angel": {"arm_add_b": (-90, -60), "hip_adduction_b": (-25, -15)},
}  # fmt: skip
_PRONE_MOVES: Final = {
    "knee_curl_r": {"knee_angle_r": (80, 110)},
    "knee_curl_l": {"knee_angle_l": (80, 110)},
    "hip_extension_r": {"hip_flexion_r": (-18, -10)},
    "hip_extension_l": {"hip_flexion_l": (-18, -10)},
    "arms_back": {"arm_flex_b": (-45, -30), "L5_S1_Flex_Ext": (5, 12)},
    "back_extension": {"L5_S1_Flex_Ext": (12, 20), "neck_flexion": (8, 15)},
}


def _supine(d: _Draft) -> None:
    _lie(d, prone=False)
    _sequence(d, _SUPINE_MOVES, (2.0, 2.8))


def _prone(d: _Draft) -> None:
    _lie(d, prone=True)
    _sequence(d, _PRONE_MOVES, (2.0, 2.8))


def _roll_over(d: _Draft) -> None:
    """Log roll from supine to prone about the body's long axis, led by head, arm and leg."""
    _lie(d, prone=False)
    side = float(d.rng.choice([-1.0, 1.0]))  # +1 rolls onto the left side
    start = d.u(0.15, 0.25) * d.duration_s
    length = d.u(0.45, 0.6) * d.duration_s
    roll = _smoothstep((d.t - start) / length)
    d.add("pelvis_rotation", side * 180.0 * roll)
    d.local_xz[:, 1] = -side * d.u(0.10, 0.14) * np.pi * roll  # rolls sideways, no slip
    d.both("ankle_angle", -d.u(15, 25) * roll)  # from the supine to the prone resting pose
    d.both("hip_flexion", -d.u(4, 9) * roll)
    d.both("arm_flex", d.u(0, 5) * roll)
    d.both("elbow_flex", -d.u(8, 12) * roll)
    lead = _bump(d.t, start - 0.1 * length, 0.35 * length, 0.1 * length, 0.5 * length)
    top = "r" if side > 0 else "l"
    d.add("neck_rotation", side * d.u(25, 40) * lead)
    d.add("L5_S1_axial_rotation", side * d.u(12, 22) * lead)
    d.add(f"arm_flex_{top}", d.u(80, 100) * lead)  # top arm reaches across
    d.add(f"arm_add_{top}", d.u(35, 50) * lead)
    d.add(f"hip_flexion_{top}", d.u(35, 50) * lead)  # top leg crosses over
    d.add(f"hip_adduction_{top}", d.u(10, 20) * lead)
    d.add(f"knee_angle_{top}", d.u(40, 60) * lead)


# --- registry ---------------------------------------------------------------------------------

_F, _B = Support.FEET, Support.BODY
_LIBRARY: Final[dict[str, tuple[MotionSpec, Callable[[_Draft], None]]]] = {
    spec.name: (spec, build)
    for spec, build in (
        (MotionSpec("walk", True, 4.0, _F, "level walking, about 1.0-1.5 m/s"), _walk),
        (MotionSpec("run", True, 3.0, _F, "running with a flight phase, about 2-3 m/s"), _run),
        (MotionSpec("squat", True, 8.0, _F, "bodyweight squats, knee 95-118 deg"), _squat),
        (MotionSpec("sit_to_stand", True, 6.0, _F, "rise from a chair and sit back"),
         _sit_to_stand),
        (MotionSpec("drop_jump", True, 3.5, _F, "drop off a 25-40 cm box, land, jump"),
         _drop_jump),
        (MotionSpec("walk_circle", False, 8.0, _F, "walking on a 1.5-3 m radius circle"),
         _walk_circle),
        (MotionSpec("change_direction", False, 5.0, _F, "walk, then a 90 deg cut"),
         _change_direction),
        (MotionSpec("supine", False, 10.0, _B, "lying on the back: leg and arm raises"),
         _supine),
        (MotionSpec("prone", False, 10.0, _B, "lying face down: knee curls, lifts"), _prone),
        (MotionSpec("roll_over", False, 5.0, _B, "log roll from supine to prone"), _roll_over),
        (MotionSpec("arm_raise", False, 8.0, _F, "standing arm flexion/abduction raises"),
         _arm_raise),
        (MotionSpec("static", False, 3.0, _F, "neutral standing for scaling, tiny sway"),
         _static),
    )
}  # fmt: skip
#: Every motion's metadata, by name.
MOTIONS: Final[dict[str, MotionSpec]] = {name: spec for name, (spec, _) in _LIBRARY.items()}


def motion_rng(name: str, seed: int, stream: int = 0) -> np.random.Generator:
    """A generator fixed by (seed, motion name, stream); the same in every process."""
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(name.encode()), stream]))


def generate_motion(
    name: str, duration_s: float | None = None, rate_hz: float = 60.0, seed: int = 0
) -> Motion:
    """Joint-angle trajectories of one library motion, with its support plan (see Motion)."""
    if name not in _LIBRARY:
        raise MotionLibraryError(f"unknown motion {name!r}; choose one of {', '.join(MOTIONS)}")
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise MotionLibraryError(f"seed must be a non-negative integer, got {seed!r}")
    spec, build = _LIBRARY[name]
    duration_s = spec.default_duration_s if duration_s is None else float(duration_s)
    if not (rate_hz > 0 and duration_s * rate_hz >= 1):
        raise MotionLibraryError(
            f"need at least 2 frames: got duration_s={duration_s} at rate_hz={rate_hz}"
        )
    draft = _Draft(duration_s, float(rate_hz), motion_rng(name, int(seed)))
    build(draft)
    return _finish(draft, spec)


def _finish(d: _Draft, spec: MotionSpec) -> Motion:
    """Put the local pelvis angles under the heading and pack everything as a Motion."""
    local = np.stack([d.q["pelvis_tilt"], d.q["pelvis_list"], d.q["pelvis_rotation"]], axis=1)
    # Heading turns about the vertical of the ground, the model's Z-X-Y sequence is body-fixed.
    pelvis = Rotation.from_euler("y", d.heading[:, None], degrees=True) * Rotation.from_euler(
        "ZXY", local, degrees=True
    )
    zxy = pelvis.as_euler("ZXY", degrees=True)
    zxy[:, 0] = np.unwrap(zxy[:, 0], period=360.0)
    zxy[:, 2] = np.unwrap(zxy[:, 2], period=360.0)
    d.q["pelvis_tilt"], d.q["pelvis_list"], d.q["pelvis_rotation"] = zxy.T
    psi = np.deg2rad(d.heading)
    fwd, right = d.local_xz.T
    d.q["pelvis_tx"] = fwd * np.cos(psi) + right * np.sin(psi)
    d.q["pelvis_tz"] = -fwd * np.sin(psi) + right * np.cos(psi)
    d.q["pelvis_ty"] = np.zeros_like(d.t)
    for name in ("knee_angle_r", "knee_angle_l", "elbow_flex_r", "elbow_flex_l"):
        d.q[name] = np.maximum(d.q[name], 0.0)  # these joints cannot hyperextend in the model
    values = np.stack([d.q[n] for n in COORDINATES], axis=1)
    coords = Coordinates(COORDINATES, values, d.t.copy())
    return Motion(
        spec, coords, d.heading.copy(), d.foot_weight.copy(), d.floor.copy(), d.flight_speed.copy()
    )
