"""IK speed: the setup as shipped vs markerflow's trimmed IK model, on one trial, side by side.

Ground truth: the generic model scaled by 1.08 with the LSTM and Body25 markers on it, moved
through a 5 s walking-like motion (pelvis, hips, knees, ankles, lumbar, arms away from their
gimbal lock); its markers, exact or with Gaussian noise, are the trial. The subject is scaled
from a static trial once, then IK runs with each configuration, interleaved, ``repeats`` times
(best time kept):

* ``shipped``: the model as scaled and the setup as shipped (coordinates clamped, lumbar
  flexion held at 0 by a coordinate task);
* ``untrimmed``: markerflow's accuracy choices (coordinates unclamped, that task off), which
  change results for the better, on the full model;
* ``trimmed``: the same plus forces, contact and display geometry and the marker-less leaf
  bodies (head, hands, toes for the LSTM set) removed: markerflow's default.

At the setup's accuracy (1e-5) the solver stops early in flat directions (arm rotations), so
two equivalent models can stop a few degrees apart there; untrimmed and trimmed are therefore
also solved once more at ``--tight-accuracy``, where their difference shows whether trimming
changed the problem (it should be ~0). Errors are max |IK - truth| over the 18 scored
rotational DOFs (pipeline.markers.ROTATIONAL_DOFS), over all moving rotations (arms too), and
over the pelvis translations.

Run: ``python -m benchmarks.ik_speed [--frames 300] [--repeats 3] [--markerset lstm]``.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.markers import (
    ANATOMICAL_MARKERS,
    KEYPOINTS,
    ROOT,
    ROTATIONAL_DOFS,
    TRANSLATIONAL_DOFS,
)
from pipeline.opensim.ik import IKResult, run_ik
from pipeline.opensim.model import (
    GENERIC_HEIGHT_M,
    add_markers,
    load_model,
    marker_positions,
    scale_uniformly,
)
from pipeline.opensim.scaling import scale_model
from pipeline.opensim.setup import markerset_files
from pipeline.stage_configs import IKConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories

SCALE = 1.08
HEIGHT_M = GENERIC_HEIGHT_M * SCALE
CONFIGS = {
    "shipped": IKConfig(trim_model=False, unclamp=False, task_weights=()),
    "untrimmed": IKConfig(trim_model=False),
    "trimmed": IKConfig(),
}


@dataclass(frozen=True)
class Row:
    name: str
    seconds: float
    ms_per_frame: float
    scored_err_deg: float
    rot_err_deg: float
    trans_err_mm: float


def truth_motion(n_frames: int, rate_hz: float = 60.0) -> Coordinates:
    """A walking-like motion (deg / m): 1 Hz cycles, pelvis travelling forward."""
    t = np.arange(n_frames) / rate_hz
    s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    curves = {
        "pelvis_tilt": 3 * s,
        "pelvis_list": 3 * c,
        "pelvis_rotation": 8 * s,
        "pelvis_tx": 1.2 * t,
        "pelvis_ty": 0.95 * SCALE + 0.02 * c,
        "pelvis_tz": 0.02 * s,
        "hip_flexion_r": 10 + 25 * s,
        "hip_adduction_r": 3 * c,
        "hip_rotation_r": 5 * s,
        "knee_angle_r": 30 + 25 * c,
        "ankle_angle_r": 10 * s,
        "subtalar_angle_r": 5 * c,
        "hip_flexion_l": 10 - 25 * s,
        "hip_adduction_l": -3 * c,
        "hip_rotation_l": -5 * s,
        "knee_angle_l": 30 - 25 * c,
        "ankle_angle_l": -10 * s,
        "subtalar_angle_l": -5 * c,
        "L5_S1_Flex_Ext": -5 + 3 * c,
        "L5_S1_Lat_Bending": 4 * s,
        "L5_S1_axial_rotation": 6 * c,
        "arm_flex_r": -20 * s,
        "arm_add_r": -60 + 5 * c,
        "arm_rot_r": 10 * s,
        "elbow_flex_r": 40 + 20 * s,
        "arm_flex_l": 20 * s,
        "arm_add_l": -60 - 5 * c,
        "arm_rot_l": -10 * s,
        "elbow_flex_l": 40 - 20 * s,
    }
    names = tuple(curves)
    return Coordinates(names, np.stack([curves[n] for n in names], axis=1), t)


def truth_markers(coords: Coordinates, rate_hz: float = 60.0) -> MarkerTrajectories:
    """The 43 anatomical markers and 20 keypoints of the truth subject at ``coords``."""
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    model = scale_uniformly(
        add_markers(load_model(lstm.model), lstm.markers, body25.markers), SCALE
    )
    names = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)
    traj = marker_positions(model, coords, names, rate_hz)
    return MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, traj.positions, rate_hz, traj.times)


def max_errors(result: Coordinates, truth: Coordinates) -> tuple[float, float, float]:
    """Max |result - truth| over truth's coordinates: scored rotations (deg), every rotation
    (deg), translations (mm)."""
    diff = {n: float(np.abs(result.column(n) - truth.column(n)).max()) for n in truth.names}
    rot = [n for n in truth.names if n not in TRANSLATIONAL_DOFS]
    return (
        max(diff[n] for n in rot if n in ROTATIONAL_DOFS),
        max(diff[n] for n in rot),
        1e3 * max(diff[n] for n in truth.names if n in TRANSLATIONAL_DOFS),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--markerset", default="lstm", choices=("lstm", "body25"))
    parser.add_argument("--noise-mm", type=float, default=0.0)
    parser.add_argument("--tight-accuracy", type=float, default=1e-7)
    parser.add_argument("--out", type=Path, default=None, help="keep outputs here")
    args = parser.parse_args()

    truth = truth_motion(args.frames)
    trial = truth_markers(truth)
    if args.noise_mm:
        rng = np.random.default_rng(0)
        noisy = trial.positions + rng.normal(0.0, args.noise_mm * 1e-3, trial.positions.shape)
        trial = MarkerTrajectories(trial.names, noisy, trial.rate_hz, trial.times)
    still = Coordinates(("pelvis_ty",), np.full((61, 1), 0.94 * SCALE), np.arange(61) / 60.0)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        scaled = scale_model(truth_markers(still), HEIGHT_M, 75.0, out, args.markerset)
        best: dict[str, IKResult] = {}
        for _ in range(args.repeats):
            for name, cfg in CONFIGS.items():
                res = run_ik(scaled.model_path, trial, out, args.markerset, name=name, config=cfg)
                if name not in best or res.seconds < best[name].seconds:
                    best[name] = res
        tight = {
            name: run_ik(
                scaled.model_path,
                trial,
                out,
                args.markerset,
                name=f"{name}_tight",
                config=replace(CONFIGS[name], accuracy=args.tight_accuracy),
            )
            for name in ("untrimmed", "trimmed")
        }
    rows = [
        Row(name, r.seconds, 1e3 * r.seconds / args.frames, *max_errors(r.coordinates, truth))
        for name, r in best.items()
    ]
    print(
        f"IK on {args.frames} frames, marker set {args.markerset}, noise {args.noise_mm:g} mm, "
        f"best of {args.repeats}"
    )
    print(
        f"{'config':10s} {'s':>6s} {'ms/frame':>9s} {'scored deg':>11s} {'all deg':>8s} {'mm':>6s}"
    )
    for r in rows:
        print(
            f"{r.name:10s} {r.seconds:6.3f} {r.ms_per_frame:9.2f} {r.scored_err_deg:11.3f} "
            f"{r.rot_err_deg:8.3f} {r.trans_err_mm:6.3f}"
        )
    for label, pair in (("1e-5", best), (f"{args.tight_accuracy:g}", tight)):
        _, rot, trans = max_errors(pair["trimmed"].coordinates, pair["untrimmed"].coordinates)
        print(
            f"trimmed vs untrimmed at accuracy {label}: max difference {rot:.4f} deg, "
            f"{trans:.4f} mm"
        )
    t = {r.name: r.seconds for r in rows}
    print(
        f"speed-up: trimmed is {t['untrimmed'] / t['trimmed']:.2f}x untrimmed, "
        f"{t['shipped'] / t['trimmed']:.2f}x shipped"
    )


if __name__ == "__main__":
    main()
