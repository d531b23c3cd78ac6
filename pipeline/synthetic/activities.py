"""Standing, jumping and lying activities: quiet standing, squats, sit-to-stand, drop jumps,
arm raises, and lying on the back or face down, with a log roll between them."""

from __future__ import annotations

from typing import Final

import numpy as np

from pipeline.synthetic.curves import Draft, bump, keyframes, smoothstep
from pipeline.synthetic.motion_types import GRAVITY_MPS2

# --- standing tasks ---------------------------------------------------------------------------


def _stand(d: Draft, abduction_deg: tuple[float, float] = (3, 8), toe_out: bool = True) -> None:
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


def static(d: Draft) -> None:
    _stand(d, abduction_deg=(8, 14))  # arms off the trunk so arm markers stay distinct
    ap = d.u(0.2, 0.5) * np.sin(2 * np.pi * d.u(0.15, 0.35) * d.t + d.u(0, 2 * np.pi))
    ml = d.u(0.1, 0.3) * np.sin(2 * np.pi * d.u(0.15, 0.35) * d.t + d.u(0, 2 * np.pi))
    d.both("ankle_angle", ap)  # ankle-strategy sway, hips counter a little
    d.both("hip_flexion", -0.4 * ap)
    d.add("pelvis_list", ml)
    d.add("hip_adduction_r", -ml)
    d.add("hip_adduction_l", ml)


def squat(d: Draft) -> None:
    _stand(d, toe_out=False)
    rep_s = min(d.u(2.2, 3.0), 0.85 * d.duration_s)
    reps = max(1, int((d.duration_s - 0.6) // rep_s))
    start = 0.5 * (d.duration_s - reps * rep_s)
    depth = sum(
        bump(d.t, start + i * rep_s, 0.42 * rep_s, 0.08 * rep_s, 0.42 * rep_s) for i in range(reps)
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


def sit_to_stand(d: Draft) -> None:
    _stand(d, toe_out=False)
    f = d.t / d.duration_s
    seat = 1.0 - smoothstep((f - d.u(0.20, 0.24)) / 0.17) + smoothstep((f - d.u(0.64, 0.68)) / 0.20)
    lean = bump(f, 0.10, 0.13, 0.02, 0.20) + bump(f, 0.56, 0.12, 0.05, 0.22)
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


def drop_jump(d: Draft) -> None:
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
        curve = keyframes(d.t, times, values)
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
    d: Draft, moves: dict[str, dict[str, tuple[float, float]]], move_s: tuple[float, float]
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
        shape = bump(d.t, start, 0.4 * length, 0.12 * length, 0.4 * length)
        for name, (lo, hi) in moves[order[i % len(order)]].items():
            if name.endswith("_b"):
                d.both(name[:-2], shape * d.u(lo, hi))
            else:
                d.add(name, shape * d.u(lo, hi))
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


def arm_raise(d: Draft) -> None:
    _stand(d)
    _sequence(d, _ARM_MOVES, (2.4, 3.2))


# --- lying ------------------------------------------------------------------------------------


def _lie(d: Draft, prone: bool) -> None:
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


def supine(d: Draft) -> None:
    _lie(d, prone=False)
    _sequence(d, _SUPINE_MOVES, (2.0, 2.8))


def prone(d: Draft) -> None:
    _lie(d, prone=True)
    _sequence(d, _PRONE_MOVES, (2.0, 2.8))


def roll_over(d: Draft) -> None:
    """Log roll from supine to prone about the body's long axis, led by head, arm and leg."""
    _lie(d, prone=False)
    side = float(d.rng.choice([-1.0, 1.0]))  # +1 rolls onto the left side
    start = d.u(0.15, 0.25) * d.duration_s
    length = d.u(0.45, 0.6) * d.duration_s
    roll = smoothstep((d.t - start) / length)
    d.add("pelvis_rotation", side * 180.0 * roll)
    d.local_xz[:, 1] = -side * d.u(0.10, 0.14) * np.pi * roll  # rolls sideways, no slip
    d.both("ankle_angle", -d.u(15, 25) * roll)  # from the supine to the prone resting pose
    d.both("hip_flexion", -d.u(4, 9) * roll)
    d.both("arm_flex", d.u(0, 5) * roll)
    d.both("elbow_flex", -d.u(8, 12) * roll)
    lead = bump(d.t, start - 0.1 * length, 0.35 * length, 0.1 * length, 0.5 * length)
    top = "r" if side > 0 else "l"
    d.add("neck_rotation", side * d.u(25, 40) * lead)
    d.add("L5_S1_axial_rotation", side * d.u(12, 22) * lead)
    d.add(f"arm_flex_{top}", d.u(80, 100) * lead)  # top arm reaches across
    d.add(f"arm_add_{top}", d.u(35, 50) * lead)
    d.add(f"hip_flexion_{top}", d.u(35, 50) * lead)  # top leg crosses over
    d.add(f"hip_adduction_{top}", d.u(10, 20) * lead)
    d.add(f"knee_angle_{top}", d.u(40, 60) * lead)
