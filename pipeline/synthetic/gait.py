"""Walking and running activities: normative gait curves (Perry & Burnfield 2010; Winter 2009;
Novacheck 1998 for running) on straight, circular and cutting paths."""

from __future__ import annotations

from typing import Final

import numpy as np

from pipeline.synthetic.curves import Draft, bump, periodic, smoothstep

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


def _gait(d: Draft, run: bool, stride_hz: np.ndarray, speed_mps: float, phase0: float) -> None:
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
            curve = periodic(knots, phase - offset, toe_off, nominal)
            mean = float(np.mean([k[1] for k in knots])) if name == "hip_flexion" else 0.0
            d.q[f"{name}_{side}"] = mean + gains[name] * (curve - mean)
    # Weight moves from the trailing to the leading foot across double support; running has
    # none, so both weights are 0 between one toe-off and the other foot's strike (flight).
    to = toe_off / 100.0
    ramp = max(to - 0.5, 0.02)
    for col, offset in ((0, 0.0), (1, 0.5)):
        s = np.mod(phase - offset, 1.0)
        up, down = smoothstep(s / ramp), smoothstep((s - to + ramp) / ramp)
        d.foot_weight[:, col] = np.where(s < to, up * (1.0 - down), 0.0)

    tau = 2.0 * np.pi * phase
    # Normative hip angles are thigh-to-pelvis with the pelvis tilted ~10 deg forward; that
    # tilt is what makes the thigh swing symmetrically about the vertical (equal leg lengths
    # in double support). The lumbar spine extends to hold the trunk at its lean.
    tilt0, lean = (-d.u(10, 16), d.u(6, 12)) if run else (-d.u(6, 12), d.u(1, 5))
    list_curve = (d.u(4, 7) if run else d.u(2.5, 4.5)) * periodic(_LIST_SHAPE, phase)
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


def _walk_speed(d: Draft) -> tuple[float, float]:
    """Walking speed (m/s) and stride frequency (Hz) from a step length that grows with speed."""
    speed = d.u(1.05, 1.55)
    step_m = (0.40 + 0.24 * speed) * d.u(0.96, 1.04)
    return speed, speed / (2.0 * step_m)


def walk(d: Draft) -> None:
    d.heading[:] = d.u(-10, 10)
    speed, stride_hz = _walk_speed(d)
    _gait(d, False, np.full_like(d.t, stride_hz), speed, d.u(0, 1))


def run(d: Draft) -> None:
    d.heading[:] = d.u(-10, 10)
    speed = d.u(2.6, 4.0)
    cadence_spm = d.u(160, 180) + 5.0 * (speed - 3.2)
    _gait(d, True, np.full_like(d.t, cadence_spm / 120.0), speed, d.u(0.0, 0.1))


def sprint(d: Draft) -> None:
    """Sprinting at 215-245 steps a minute (recreational to trained sprinters' step rates), the
    gait gains of a 5.5-7.5 m/s run (about 4.5-6 m/s over the ground, as rendered), with the
    trunk leaning forward."""
    d.heading[:] = d.u(-10, 10)
    speed = d.u(5.5, 7.5)
    cadence_spm = d.u(215, 245)
    _gait(d, True, np.full_like(d.t, cadence_spm / 120.0), speed, d.u(0.0, 0.1))
    d.add("pelvis_tilt", -d.u(3, 8))  # anterior, as in squat
    d.add("L5_S1_Flex_Ext", -d.u(5, 12))  # forward, as in sit_to_stand's lean


def walk_circle(d: Draft) -> None:
    speed, stride_hz = _walk_speed(d)
    radius_m, turn = d.u(1.5, 3.0), float(d.rng.choice([-1.0, 1.0]))
    d.heading[:] = d.u(-10, 10) + turn * np.rad2deg(speed / radius_m) * d.t
    _gait(d, False, np.full_like(d.t, stride_hz), speed, d.u(0, 1))
    d.add("pelvis_list", -turn * d.u(1, 3))  # lean into the circle
    d.add("L5_S1_Lat_Bending", -turn * d.u(2, 4))


def change_direction(d: Draft) -> None:
    speed, stride_hz = _walk_speed(d)
    turn = float(d.rng.choice([-1.0, 1.0])) * d.u(85, 95)
    cut_s, turn_s = d.u(0.40, 0.55) * d.duration_s, d.u(0.5, 0.8)
    d.heading[:] = d.u(-10, 10) + turn * smoothstep((d.t - cut_s) / turn_s)
    around = bump(d.t, cut_s - 0.4, 0.4, 0.2 * turn_s, turn_s)
    _gait(d, False, stride_hz * (1.0 - 0.12 * around), speed, d.u(0, 1))
    side = np.sign(turn)
    d.add("L5_S1_axial_rotation", side * d.u(10, 18) * around)  # trunk leads the pelvis
    d.add("neck_rotation", side * d.u(10, 20) * around)  # and the head leads the trunk
    d.add("L5_S1_Lat_Bending", -side * d.u(4, 8) * around)
    d.add("pelvis_list", -side * d.u(1, 3) * around)
    d.both("knee_angle", d.u(5, 10) * around)  # crouch into the cut
    d.both("hip_flexion", d.u(3, 8) * around)
