"""Keypoint placements: body-frame offsets, mirroring, files, and the rotations they ride on."""

import numpy as np
import pytest

from pipeline.markers import KEYPOINTS, ROOT
from pipeline.synthetic.subjects import KEYPOINT_MARKERS
from pipeline.synthetic.trials import synthesize_trial
from training.placement import (
    PlacementError,
    keypoint_bodies,
    load_placement,
    mirrored,
    random_offsets,
    shift_keypoints,
    trial_rotations,
)


def test_shift_moves_each_keypoint_in_its_body_frame_and_recomputes_mid_hip() -> None:
    kp = np.random.default_rng(0).normal(size=(4, 20, 3))
    rot = np.broadcast_to(np.eye(3), (4, 19, 3, 3)).copy()
    rot[:, :, :, :] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 deg about z
    offsets = np.zeros((19, 3))
    offsets[KEYPOINT_MARKERS.index("RHip")] = [0.02, 0.0, 0.0]
    out = shift_keypoints(kp, rot, offsets)
    r = KEYPOINTS.index("RHip")
    np.testing.assert_allclose(out[:, r] - kp[:, r], [[0.0, 0.02, 0.0]] * 4, atol=1e-12)
    untouched = [i for i, k in enumerate(KEYPOINTS) if k not in ("RHip", ROOT)]
    np.testing.assert_array_equal(out[:, untouched], kp[:, untouched])
    hips = [KEYPOINTS.index("RHip"), KEYPOINTS.index("LHip")]
    np.testing.assert_allclose(out[:, KEYPOINTS.index(ROOT)], out[:, hips].mean(axis=1))
    with pytest.raises(PlacementError):
        shift_keypoints(kp, rot, np.zeros((20, 3)))


def test_mirrored_negates_z_on_the_left_and_keeps_the_neck_on_the_midline() -> None:
    sided = {k if k == "Neck" else k[1:]: np.array([0.01, 0.02, 0.03]) for k in KEYPOINT_MARKERS}
    out = mirrored(sided)
    np.testing.assert_allclose(out[KEYPOINT_MARKERS.index("RHip")], [0.01, 0.02, 0.03])
    np.testing.assert_allclose(out[KEYPOINT_MARKERS.index("LHip")], [0.01, 0.02, -0.03])
    np.testing.assert_allclose(out[KEYPOINT_MARKERS.index("Neck")], [0.01, 0.02, 0.0])


def test_random_offsets_lengths_stay_in_range() -> None:
    off = random_offsets(np.random.default_rng(3), 0.02, 0.04)
    n = np.linalg.norm(off, axis=1)
    assert off.shape == (19, 3) and n.min() >= 0.02 - 1e-12 and n.max() <= 0.04 + 1e-12
    assert np.ptp(n) > 0.005  # lengths vary


def test_rotations_carry_body_fixed_vectors() -> None:
    """Two keypoints on the torso: their difference is R(t) (loc_R - loc_L) scale, every frame."""
    trial = synthesize_trial("squat", 11, duration_s=1.0)
    rot = trial_rotations(trial.subject, trial.coordinates)
    assert rot.shape == (trial.keypoints.n_frames, 19, 3, 3)
    rtr = np.einsum("tkji,tkjl->tkil", rot, rot)
    np.testing.assert_allclose(rtr, np.broadcast_to(np.eye(3), rtr.shape), atol=1e-9)
    r, lft = KEYPOINT_MARKERS.index("RShoulder"), KEYPOINT_MARKERS.index("LShoulder")
    assert keypoint_bodies()[r] == keypoint_bodies()[lft] == "torso"
    kp = trial.keypoints_clean.positions
    diff = kp[:, KEYPOINTS.index("RShoulder")] - kp[:, KEYPOINTS.index("LShoulder")]
    local = np.einsum("tji,tj->ti", rot[:, r], diff)  # R^T diff: constant in the torso frame
    np.testing.assert_allclose(local, np.broadcast_to(local[0], local.shape), atol=1e-9)
    assert abs(local[0, 2]) > 0.3 and np.abs(local[0, :2]).max() < 1e-6  # shoulders differ in z


def test_placement_files_load_and_unknown_names_are_refused() -> None:
    fitted = load_placement("v03_fitted")
    assert fitted.offsets_m.shape == (19, 3) and "fitted" in fitted.source
    assert 0.005 < np.linalg.norm(fitted.offsets_m, axis=1).max() < 0.08
    blaze = load_placement("blazepose")
    moved = [k for k, o in zip(KEYPOINT_MARKERS, blaze.offsets_m, strict=True) if o.any()]
    assert moved == ["RBigToe", "LBigToe"] and "Markers_BlazePose.xml" in blaze.source
    with pytest.raises(PlacementError, match="known: blazepose"):
        load_placement("nope")
