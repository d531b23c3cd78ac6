"""Synthetic motion library: joint-angle trajectories for the Pose2Sim "simple" model.

Every motion is built from smooth, coordinated curves: periodic splines through normative gait
key points (Perry & Burnfield 2010; Winter 2009; Novacheck 1998 for running), smooth-step
bumps, and monotone key frames. No random noise passes for motion: a seed only varies the
parameters (speed, cadence, depth, amplitudes, phase, order of movements) inside realistic
ranges, deterministically.

The activities live in pipeline.synthetic.gait and pipeline.synthetic.activities, built from
pipeline.synthetic.curves; coordinates, sign conventions and the Motion type are in
pipeline.synthetic.motion_types. This module is the registry and the entry point.

Ground contact is not solved here: a Motion carries its support plan, and
pipeline.synthetic.trials sets pelvis_tx/ty/tz on the subject's model so the feet stay planted
without sliding (ballistic in flight) or the lying body rests on the floor.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from typing import Final

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.errors import MotionLibraryError
from pipeline.synthetic.activities import (
    arm_raise,
    drop_jump,
    prone,
    roll_over,
    sit_to_stand,
    squat,
    static,
    supine,
)
from pipeline.synthetic.curves import Draft
from pipeline.synthetic.gait import change_direction, run, sprint, walk, walk_circle
from pipeline.synthetic.motion_types import COORDINATES, Motion, MotionSpec, Support
from pipeline.trajectories import Coordinates

_F, _B = Support.FEET, Support.BODY
_LIBRARY: Final[dict[str, tuple[MotionSpec, Callable[[Draft], None]]]] = {
    spec.name: (spec, build)
    for spec, build in (
        (MotionSpec("walk", True, 4.0, _F, "level walking, about 1.0-1.5 m/s"), walk),
        (MotionSpec("run", True, 3.0, _F, "running with a flight phase, about 2-3 m/s"), run),
        (MotionSpec("sprint", False, 3.0, _F, "sprinting, about 4.5-6 m/s"), sprint),
        (MotionSpec("squat", True, 8.0, _F, "bodyweight squats, knee 95-118 deg"), squat),
        (MotionSpec("sit_to_stand", True, 6.0, _F, "rise from a chair and sit back"),
         sit_to_stand),
        (MotionSpec("drop_jump", True, 3.5, _F, "drop off a 25-40 cm box, land, jump"),
         drop_jump),
        (MotionSpec("walk_circle", False, 8.0, _F, "walking on a 1.5-3 m radius circle"),
         walk_circle),
        (MotionSpec("change_direction", False, 5.0, _F, "walk, then a 90 deg cut"),
         change_direction),
        (MotionSpec("supine", False, 10.0, _B, "lying on the back: leg and arm raises"),
         supine),
        (MotionSpec("prone", False, 10.0, _B, "lying face down: knee curls, lifts"), prone),
        (MotionSpec("roll_over", False, 5.0, _B, "log roll from supine to prone"), roll_over),
        (MotionSpec("arm_raise", False, 8.0, _F, "standing arm flexion/abduction raises"),
         arm_raise),
        (MotionSpec("static", False, 3.0, _F, "neutral standing for scaling, tiny sway"),
         static),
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
    draft = Draft(duration_s, float(rate_hz), motion_rng(name, int(seed)))
    build(draft)
    return _finish(draft, spec)


def _finish(d: Draft, spec: MotionSpec) -> Motion:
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
