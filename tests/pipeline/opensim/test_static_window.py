"""The still-window search: placement, relaxation, failure, roots and NaN handling."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.errors import StaticTrialError
from pipeline.opensim.static_window import find_static_window, find_stillest_window
from pipeline.stage_configs import StaticWindowConfig
from pipeline.trajectories import MarkerTrajectories

RATE_HZ = 30.0
NAMES = ("midHip", "RKnee", "LKnee", "RAnkle", "LAnkle", "RShoulder", "LShoulder", "Neck")


def _trial(
    duration_s: float, still: tuple[float, float] | None, jitter_mm: float = 0.0, seed: int = 0
) -> MarkerTrajectories:
    """Markers swinging 40 mm around a body that walks forward, except during ``still``
    (seconds), where they hold their pose up to ``jitter_mm`` of uniform noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    base = rng.uniform(-0.5, 0.5, (len(NAMES), 3)) + [0.0, 1.0, 0.0]
    swing = 0.04 * np.sin(2 * np.pi * 1.3 * t)[:, None, None] * rng.normal(size=(1, len(NAMES), 3))
    if still is not None:
        swing[(t >= still[0]) & (t <= still[1])] = 0.0
    noise = rng.uniform(-0.5, 0.5, (len(t), len(NAMES), 3)) * jitter_mm * 1e-3 / np.sqrt(3)
    pos = base + swing + noise
    pos[:, :, 0] += 0.8 * t[:, None]  # walking forward: removed by expressing markers vs root
    pos[:, 0] = base[0]
    pos[:, 0, 0] += 0.8 * t
    return MarkerTrajectories.from_array(NAMES, pos, RATE_HZ)


#: These tests check the search itself on abrupt still segments; smoothing would blur edges.
RAW = StaticWindowConfig(smoothing_cutoff_hz=None)


def test_finds_the_inserted_still_segment() -> None:
    traj = _trial(6.0, still=(3.0, 4.4))
    w = find_static_window(traj, RAW)
    assert 3.0 - 1e-9 <= w.start_s and w.end_s <= 4.4 + 1e-9
    assert w.duration_s == pytest.approx(1.0)
    assert w.threshold_mm == 3.0
    assert w.motion_mm < 1e-6
    assert w.root == "midHip"
    assert w.stop - w.start == 31


def test_relaxes_the_threshold_until_a_window_qualifies() -> None:
    traj = _trial(5.0, still=(1.0, 2.5), jitter_mm=6.0)
    w = find_static_window(traj, RAW)
    assert 1.0 - 1e-9 <= w.start_s and w.end_s <= 2.5 + 1e-9
    assert 3.0 < w.threshold_mm <= 15.0
    assert w.motion_mm < w.threshold_mm


def test_shorter_window_when_no_full_second_is_still() -> None:
    traj = _trial(5.0, still=(2.0, 2.7))
    w = find_static_window(traj, RAW)
    assert w.threshold_mm == 3.0
    assert 0.5 - 1e-9 <= w.duration_s < 1.0
    assert 2.0 - 1e-9 <= w.start_s and w.end_s <= 2.7 + 1e-9


def test_video_jitter_is_not_motion() -> None:
    """18 mm of Gaussian keypoint jitter (as from a pose estimator) on a still stance: the raw
    range test fails, the default low-pass sees the stillness."""
    traj = _trial(5.0, still=(1.0, 4.0))
    noisy = traj.positions + np.random.default_rng(3).normal(0, 0.018, traj.positions.shape)
    noisy = MarkerTrajectories(traj.names, noisy, traj.rate_hz, traj.times)
    with pytest.raises(StaticTrialError):
        find_static_window(noisy, RAW)
    w = find_static_window(noisy)
    assert 1.0 - 0.3 <= w.start_s and w.end_s <= 4.0 + 0.3


def test_raises_when_nothing_is_still() -> None:
    with pytest.raises(StaticTrialError, match=r"no window of at least 0\.5 s .* less than 15 mm"):
        find_static_window(_trial(4.0, still=None))


def test_a_short_static_trial_uses_its_stillest_few_frames() -> None:
    """12 frames (0.2 s at 60 Hz) still, then 4 moving: the 12 still frames are the window."""
    still = _trial(0.3, still=(0.0, 0.3), jitter_mm=1.0)
    moving = _trial(0.3, still=None, seed=1)
    pos = np.concatenate([still.positions[:6], moving.positions[:3], still.positions[6:]])
    traj = MarkerTrajectories.from_array(NAMES, pos, RATE_HZ)
    w = find_static_window(traj, RAW)
    assert (w.start, w.stop) in ((0, 6), (9, 15))  # one of the two still stretches
    assert w.stop - w.start >= 3 and w.motion_mm < 3.0
    short = find_static_window(still, RAW)
    assert (short.start, short.stop) == (0, still.n_frames) and short.motion_mm < 3.0


def test_raises_on_a_trial_too_short() -> None:
    with pytest.raises(StaticTrialError, match="shorter than the 5 frames"):
        find_static_window(_trial(0.1, still=(0.0, 0.1)))


def test_stillest_window_of_a_moving_trial() -> None:
    traj = _trial(4.0, still=(2.0, 2.3))  # no 0.5 s still stretch, a 0.3 s pause
    with pytest.raises(StaticTrialError):
        find_static_window(traj, RAW)
    w = find_stillest_window(traj, 0.2, RAW)
    assert 2.0 - 1e-9 <= w.start_s and w.end_s <= 2.3 + 1e-9
    assert w.stop - w.start == 7 and w.motion_mm < 1e-6 and w.threshold_mm == np.inf
    moving = find_stillest_window(_trial(4.0, still=None), 0.2, RAW)
    assert moving.motion_mm > 1.0  # however much it moves, it is reported


def test_root_falls_back_to_the_pelvis_markers() -> None:
    traj = _trial(4.0, still=(1.0, 2.5))
    names = ("r.ASIS_study", "L.ASIS_study", "r.PSIS_study", "L.PSIS_study") + NAMES[1:]
    pos = np.concatenate([np.repeat(traj.positions[:, :1], 3, axis=1), traj.positions], axis=1)
    w = find_static_window(MarkerTrajectories(names, pos, RATE_HZ, traj.times))
    assert w.root.startswith("mean of r.ASIS_study")
    assert 1.0 - 1e-9 <= w.start_s and w.end_s <= 2.5 + 1e-9


def test_a_marker_lost_in_the_still_window_is_ignored_there() -> None:
    traj = _trial(5.0, still=(2.0, 3.5))
    pos = traj.positions.copy()
    pos[[int(2.4 * RATE_HZ), int(2.8 * RATE_HZ), int(3.2 * RATE_HZ)], 3] = (
        np.nan
    )  # an ankle flickers
    w = find_static_window(MarkerTrajectories(traj.names, pos, RATE_HZ, traj.times))
    assert 2.0 - 1e-9 <= w.start_s and w.end_s <= 3.5 + 1e-9
    with pytest.raises(StaticTrialError):
        find_static_window(
            MarkerTrajectories(traj.names, pos, RATE_HZ, traj.times),
            StaticWindowConfig(min_marker_fraction=1.0, max_threshold_mm=3.0),
        )
