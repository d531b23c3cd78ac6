import numpy as np
import pytest

from pipeline.errors import HeightEstimateError
from pipeline.subject_height import estimate_height
from pipeline.synthetic.trials import synthesize_trial
from pipeline.trajectories import MarkerTrajectories


@pytest.mark.parametrize(("seed", "motion"), [(1, "walk"), (2, "squat"), (5, "static")])
def test_height_of_synthetic_subjects(seed: int, motion: str) -> None:
    """Subjects of known height (1.63, 1.82, 1.78 m), with 10 mm keypoint noise."""
    trial = synthesize_trial(motion, seed, noise_mm=10.0, duration_s=2.0)
    estimate = estimate_height(trial.keypoints)
    assert estimate.height_m == pytest.approx(trial.subject.height_m, rel=0.02)
    assert estimate.frames_used >= 10
    assert set(estimate.segments_m) == {"heel_ankle", "ankle_knee", "knee_hip", "hip_shoulder"}


def test_height_survives_bad_frames_and_one_missing_leg() -> None:
    trial = synthesize_trial("walk", 2, noise_mm=5.0, duration_s=2.0)
    pos = trial.keypoints.positions.copy()
    names = trial.keypoints.names
    pos[::7, names.index("RKnee")] += 0.3  # every seventh frame's knee is 30 cm off
    pos[:, names.index("LAnkle")] = np.nan  # one leg's ankle never seen
    kp = MarkerTrajectories.from_array(names, pos, trial.keypoints.rate_hz)
    estimate = estimate_height(kp)
    assert estimate.height_m == pytest.approx(trial.subject.height_m, rel=0.03)


def test_height_needs_the_legs() -> None:
    trial = synthesize_trial("static", 1, duration_s=1.0)
    pos = trial.keypoints.positions.copy()
    names = trial.keypoints.names
    pos[:, [names.index("RHeel"), names.index("LHeel")]] = np.nan
    with pytest.raises(HeightEstimateError, match="heel-to-ankle.*give subject.height_m"):
        estimate_height(MarkerTrajectories.from_array(names, pos, trial.keypoints.rate_hz), "walk")
    short = MarkerTrajectories.from_array(names[:5], pos[:, :5], trial.keypoints.rate_hz)
    with pytest.raises(HeightEstimateError, match="no .*RAnkle"):
        estimate_height(short)
