import numpy as np

from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS
from pipeline.run.process import enhanced_frames_only
from pipeline.trajectories import MarkerTrajectories


def test_frames_without_all_enhanced_markers_are_blanked() -> None:
    names = ANATOMICAL_MARKERS + KEYPOINTS
    pos = np.random.default_rng(0).normal(size=(6, len(names), 3))
    pos[2, names.index("r.ASIS_study")] = np.nan  # one body marker missing on frame 2
    pos[4, names.index("RBigToe")] = np.nan  # a keypoint alone missing: frame 4 is kept
    out = enhanced_frames_only(MarkerTrajectories.from_array(names, pos, 60.0))
    assert np.isnan(out.positions[2]).all()
    assert np.isfinite(out.positions[[0, 1, 3, 5]]).all()
    assert np.isfinite(out.positions[4, : len(ANATOMICAL_MARKERS)]).all()
