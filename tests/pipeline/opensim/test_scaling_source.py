"""Scaling without a static trial (pipeline.opensim.scaling_source): on a squat that holds
still at its bottom, the model is scaled on the frames where the subject stands, all of them,
not on the stillest window; the truth subject is recovered, posed standing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import StaticTrialError
from pipeline.io.mot import read_mot
from pipeline.io.trc import read_trc, write_trc
from pipeline.opensim.scaling_frames import FrameCriteria
from pipeline.opensim.scaling_source import (
    marker_pairs,
    scale_on_sources,
    scaling_sources,
    whole_trial_source,
)
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates, MarkerTrajectories
from tests.pipeline.opensim.uniform_subject import HEIGHT_M, SCALE, render

RATE_HZ = 30.0
THIGH_M, SHANK_M = 0.41 * SCALE, 0.43 * SCALE  # about the model's; keeps the feet down


def _squat() -> Coordinates:
    """3 s: stand 0.5 s, down 0.75 s, hold the bottom 1 s (the stillest stretch), up."""
    t = np.arange(int(3 * RATE_HZ)) / RATE_HZ
    depth = np.interp(t, [0, 0.5, 1.25, 2.25, 3.0], [0, 0, 1, 1, 0])
    depth = 0.5 - 0.5 * np.cos(np.pi * depth)  # smooth ends
    hip, knee = np.radians(80) * depth, np.radians(90) * depth
    drop = THIGH_M * (1 - np.cos(hip)) + SHANK_M * (1 - np.cos(knee - hip))
    values = {
        "pelvis_ty": 0.94 * SCALE - drop,
        "hip_flexion_r": np.degrees(hip),
        "hip_flexion_l": np.degrees(hip),
        "knee_angle_r": np.degrees(knee),
        "knee_angle_l": np.degrees(knee),
        "ankle_angle_r": np.degrees(knee - hip),
        "ankle_angle_l": np.degrees(knee - hip),
        "arm_add_r": np.full_like(t, -10.0),
        "arm_add_l": np.full_like(t, -10.0),
    }
    return Coordinates(tuple(values), np.stack(list(values.values()), axis=1), t)


@pytest.fixture(scope="module")
def squat(truth_model: osim.Model, tmp_path_factory: pytest.TempPathFactory) -> tuple:
    coords = _squat()
    path = tmp_path_factory.mktemp("squat") / "markers.trc"
    write_trc(path, render(truth_model, coords, RATE_HZ))
    return coords, path


def test_no_static_trial_scales_on_the_standing_frames(squat: tuple, tmp_path: Path) -> None:
    coords, path = squat
    sources = scaling_sources(None, [("squat", path)])
    whole, *fallbacks = sources
    on = whole.describe()
    assert on["method"] == "whole trial" and on["level"] == "standing"
    assert on["frames_of"] == coords.values.shape[0] and on["frames"] >= 10
    # the fallbacks are the stillest windows: the bottom of the squat
    assert fallbacks and all(s.describe()["method"] == "window" for s in fallbacks)
    bottom = fallbacks[0].window
    knee = coords.column("knee_angle_r")
    assert knee[bottom.start : bottom.stop].min() > 80

    scaled = scale_on_sources(sources, HEIGHT_M, 70.0, tmp_path)
    assert scaled.source is whole and scaled.refused == ()
    for body, factors in scaled.result.scale_factors.items():
        assert factors == pytest.approx((SCALE,) * 3, rel=0.01), body
    assert scaled.result.marker_rms_m is not None and scaled.result.marker_rms_m < 0.01
    # the pose the generic model was scaled in stands: no crouch, no flipped foot
    pose = read_mot(tmp_path / "static_pose_lstm.mot")
    for dof in ("knee_angle_r", "knee_angle_l", "hip_flexion_r", "hip_flexion_l"):
        assert abs(pose.column(dof)[0]) < 15, dof
    for dof in ("ankle_angle_r", "ankle_angle_l", "subtalar_angle_r", "subtalar_angle_l"):
        assert abs(pose.column(dof)[0]) < 15, dof


def test_several_trials_pool_their_frames(squat: tuple, tmp_path: Path) -> None:
    coords, path = squat
    sources = scaling_sources(None, [("a", path), ("b", path), ("gone", tmp_path / "x.trc")])
    pooled, each_a = sources[0].describe(), sources[1].describe()
    assert pooled["trial"] == "a, b" and each_a["trial"] == "a"
    assert pooled["frames"] > each_a["frames"] and pooled["frames_of"] == 2 * each_a["frames_of"]
    assert len(sources) == 3


def test_a_trial_that_never_sees_its_markers_is_refused(tmp_path: Path) -> None:
    names = ("Neck", "RHip", "LHip")
    blind = MarkerTrajectories(names, np.full((30, 3, 3), np.nan), 30.0, np.arange(30) / 30.0)
    path = write_trc(tmp_path / "markers.trc", blind)
    with pytest.raises(StaticTrialError, match="add a static trial"):
        scaling_sources(None, [("blind", path)])


def test_a_long_trial_sends_at_most_max_frames(squat: tuple) -> None:
    _, path = squat
    files = markerset_files("lstm")
    capped = FrameCriteria(max_frames=12, trim_fraction=0.0)
    source = whole_trial_source([("squat", read_trc(path))], files, marker_pairs(files), capped)
    assert source is not None and source.markers.n_frames == 12
    assert source.window.end_s == pytest.approx(11 / RATE_HZ)
