"""Choosing the frames of a moving trial to scale on (pipeline.opensim.scaling_frames): on
synthetic motions whose true coordinates say how flexed each frame is."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.opensim.scaling_frames import (
    FrameCriteria,
    aligned_frames,
    complete_frames,
    kabsch,
    pair_distances,
    pose_measures,
    qualifying,
    typical_frames,
)
from pipeline.synthetic.trials import synthesize_trial
from pipeline.trajectories import MarkerTrajectories


def _markers(motion: str, noise_mm: float = 0.0, duration_s: float = 3.0) -> tuple:
    trial = synthesize_trial(motion, 7, noise_mm=noise_mm, duration_s=duration_s)
    return trial, trial.markers.merged(trial.keypoints)


def test_a_squat_is_scaled_on_its_standing_frames_not_its_bottom() -> None:
    trial, markers = _markers("squat", noise_mm=18.0)
    levels = qualifying("squat", markers, FrameCriteria())
    chosen = levels["standing"].indices
    assert chosen.size >= 10
    knee = np.maximum(
        np.abs(trial.coordinates.column("knee_angle_r")),
        np.abs(trial.coordinates.column("knee_angle_l")),
    )
    assert knee.max() > 60  # the squat goes deep ...
    assert knee[chosen].max() < 50  # ... and none of its deep frames is chosen
    assert np.median(knee[chosen]) < 20


def test_measures_of_a_standing_frame() -> None:
    _, markers = _markers("static", duration_s=1.0)
    meas = pose_measures(markers)
    assert meas is not None
    assert np.nanmax(meas["knee"]) < 15 and np.nanmax(meas["hip"]) < 15
    assert np.nanmax(meas["tilt"]) < 15 and np.nanmax(meas["foot"]) < 0.03
    assert np.nanmedian(meas["speed"]) < 0.05
    assert pose_measures(markers.select(("Neck", "RHip"))) is None


def test_lying_down_falls_back_to_straight_legs() -> None:
    _, markers = _markers("supine")
    levels = qualifying("supine", markers, FrameCriteria())
    assert levels["standing"].indices.size == 0  # the trunk is horizontal throughout
    assert levels["straight legs"].indices.size >= 10


def test_least_flexed_frames_are_the_last_resort() -> None:
    _, markers = _markers("sit_to_stand", duration_s=1.0)
    strict = FrameCriteria(max_knee_flexion_deg=5.0, max_hip_flexion_deg=5.0)
    levels = qualifying("sts", markers, strict)
    least = levels["least flexed"]
    assert least.indices.size == max(strict.min_frames, markers.n_frames // 5)
    others = np.setdiff1d(np.arange(markers.n_frames), least.indices)
    flexion = np.maximum(*(pose_measures(markers)[k] for k in ("knee", "hip")))
    assert flexion[least.indices].max() <= flexion[others].min() + 1e-9


def test_frames_missing_a_common_marker_are_not_used() -> None:
    _, markers = _markers("static", duration_s=1.0)
    pos = markers.positions.copy()
    pos[3, markers.names.index("r_ankle_study")] = np.nan
    pos[:, markers.names.index("LBigToe")] = np.nan  # never seen: not required
    ok = complete_frames(
        MarkerTrajectories(markers.names, pos, markers.rate_hz, markers.times), 0.8
    )
    assert not ok[3] and ok[np.arange(len(ok)) != 3].all()


def test_atypical_frames_are_trimmed() -> None:
    rng = np.random.default_rng(0)
    d = 0.4 + 0.002 * rng.standard_normal((50, 6))
    d[[4, 17]] *= 1.3  # two frames with mistracked segments
    keep = typical_frames(d, trim_fraction=0.4, min_frames=10)
    assert keep.size == 30 and 4 not in keep and 17 not in keep
    assert typical_frames(d[:8], 0.4, 10).size == 8  # too few to trim


def test_kabsch_recovers_a_rigid_motion() -> None:
    rng = np.random.default_rng(1)
    src = rng.standard_normal((6, 3))
    angle = np.radians(70)
    rot = np.array(
        [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    )
    dst = src @ rot.T + np.array([2.0, 0.1, -3.0])
    r, t = kabsch(src, dst)
    assert np.allclose(src @ r.T + t, dst)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_aligned_walk_frames_keep_their_distances_and_stand_in_one_place() -> None:
    _, markers = _markers("walk_circle")
    frames = markers.positions[::10]
    aligned = aligned_frames(list(frames), markers.names, frames[0])
    pairs = [("r_knee_study", "r_ankle_study"), ("RShoulder", "RElbow"), ("RHip", "LAnkle")]
    before = pair_distances(
        MarkerTrajectories(markers.names, frames, 6.0, np.arange(len(frames))), pairs
    )
    after = pair_distances(
        MarkerTrajectories(markers.names, aligned, 6.0, np.arange(len(frames))), pairs
    )
    assert np.allclose(before, after, atol=1e-9)  # rigid: what scaling reads is unchanged
    pelvis = markers.names.index("midHip")
    spread_before = np.ptp(frames[:, pelvis, [0, 2]], axis=0).max()
    spread_after = np.ptp(aligned[:, pelvis, [0, 2]], axis=0).max()
    assert spread_before > 1.0 and spread_after < 0.05
