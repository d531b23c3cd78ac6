"""Chunked, parallel IK: chunk layout, and the stitched result against one serial solve."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pipeline.io.mot import read_mot
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, ROOT, TRANSLATIONAL_DOFS
from pipeline.opensim.ik import IKResult, run_ik
from pipeline.opensim.ik_chunks import ChunkConfig, _unwrap, chunk_spans, run_ik_chunked
from pipeline.opensim.model import add_markers, load_model, marker_positions, scale_uniformly
from pipeline.opensim.setup import markerset_files
from pipeline.stage_configs import IKConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories


@pytest.mark.parametrize(
    ("n", "workers"), [(100, 2), (121, 2), (1000, 4), (37, 3), (500, 16), (100, 1)]
)
def test_chunks_tile_the_trial_and_balance_the_work(n: int, workers: int) -> None:
    cfg = ChunkConfig(overlap_frames=10, min_chunk_frames=20)
    spans = chunk_spans(n, workers, cfg)
    assert spans[0][:2] == (0, 0) and spans[-1][2] == n
    for (_, _, stop), (solve, keep, _) in zip(spans, spans[1:], strict=False):
        assert keep == stop  # kept ranges tile [0, n)
        assert solve == keep - cfg.overlap_frames  # warm-up frames before each later chunk
    kept = [stop - keep for _, keep, stop in spans]
    assert min(kept) >= cfg.min_chunk_frames or len(spans) == 1
    solved = [stop - solve for solve, _, stop in spans]
    assert max(solved) - min(solved) <= 2  # every process solves about as many frames
    assert len(spans) <= workers


def test_a_short_trial_is_one_chunk() -> None:
    assert chunk_spans(30, 2) == [(0, 0, 30)]
    with pytest.raises(ValueError, match="ik_workers must be 1 or more"):
        chunk_spans(100, 0)


def _result(values: list[list[float]], first: int) -> IKResult:
    t = (first + np.arange(len(values))) / 60.0
    coords = Coordinates(("pelvis_rotation", "pelvis_tx"), np.array(values, float), t)
    none = np.zeros(len(values))
    p = Path("unused")
    return IKResult(p, p, coords, none, none, 0.0, (), (), (), p)


def test_a_chunk_is_shifted_by_whole_turns_to_continue_the_previous_one() -> None:
    trial = MarkerTrajectories(("m",), np.zeros((6, 1, 3)), 60.0, np.arange(6) / 60.0)
    prev = _result([[178.0, 361.0], [179.5, 362.0], [181.0, 363.0]], 0)  # turned past 180
    cur = _result([[-178.9, 363.0], [-177.0, 364.0], [-175.0, 365.0]], 2)  # from frame 2
    out = _unwrap(trial, [prev, cur])
    assert out[0] is prev
    np.testing.assert_allclose(out[1].coordinates.column("pelvis_rotation"), [181.1, 183, 185])
    np.testing.assert_array_equal(out[1].coordinates.column("pelvis_tx"), [363, 364, 365])
    again = _unwrap(trial, [prev, _result([[-178.8, 363.0]], 3)])  # no frame in common
    assert again[1].coordinates.column("pelvis_rotation")[0] == pytest.approx(181.2)


def _walk(n: int, rate_hz: float = 60.0) -> Coordinates:
    t = np.arange(n) / rate_hz
    s, c = np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)
    curves = {
        "pelvis_tilt": 3 * s,
        "pelvis_rotation": 8 * s,
        "pelvis_tx": 1.2 * t,
        "pelvis_ty": 1.0 + 0.02 * c,
        "hip_flexion_r": 10 + 25 * s,
        "knee_angle_r": 30 + 25 * c,
        "ankle_angle_r": 10 * s,
        "hip_flexion_l": 10 - 25 * s,
        "knee_angle_l": 30 - 25 * c,
        "L5_S1_axial_rotation": 6 * c,
        "arm_flex_r": -20 * s,
        "arm_add_r": -60 + 5 * c,
        "elbow_flex_r": 40 + 20 * s,
        "arm_flex_l": 20 * s,
        "arm_add_l": -60 - 5 * c,
    }
    return Coordinates(tuple(curves), np.stack(list(curves.values()), axis=1), t)


_MARKERS = ANATOMICAL_MARKERS + tuple("CHip" if k == ROOT else k for k in KEYPOINTS)


def _scaled_model(tmp_path: Path) -> tuple[Any, Path]:
    """The LSTM-marked model with the keypoint markers too, 5% larger, and its file."""
    lstm, body25 = markerset_files("lstm"), markerset_files("body25")
    model = scale_uniformly(add_markers(load_model(lstm.model), lstm.markers, body25.markers), 1.05)
    model_path = tmp_path / "model.osim"
    model.printToXML(str(model_path))
    return model, model_path


@pytest.mark.slow
def test_stitched_ik_equals_the_serial_solve(tmp_path: Path) -> None:
    model, model_path = _scaled_model(tmp_path)
    truth = _walk(150)
    traj = marker_positions(model, truth, _MARKERS, 60.0)
    pos = traj.positions + np.random.default_rng(1).normal(0, 0.004, traj.positions.shape)
    pos[48:53, :10] = np.nan  # a gap across chunk 1's start (frame 50, kept from 51)
    trial = MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, pos, 60.0, traj.times)
    # Stitching is exact when the solver converges. At the setups' 1e-5 it stops early in the
    # arms' flat directions and the result depends on the frame IK started from; at 1e-7 the
    # arms still wander by up to 0.07 deg on some CPUs; at the default 1e-8 every DOF agrees.
    cfg = IKConfig(opensim_log_level="error")

    serial = run_ik(model_path, trial, tmp_path / "serial", name="walk", config=cfg)
    chunked = run_ik_chunked(
        model_path, trial, tmp_path / "chunked", name="walk", config=cfg, workers=3
    )
    res = chunked.result
    assert [a for a, _, _ in chunked.spans] == [0, 50, 100]
    assert res.coordinates.names == serial.coordinates.names
    np.testing.assert_allclose(res.coordinates.times, serial.coordinates.times, atol=1e-6)
    diff = np.abs(res.coordinates.values - serial.coordinates.values).max(axis=0)
    per_dof = dict(zip(res.coordinates.names, diff, strict=True))
    rot = {n: d for n, d in per_dof.items() if n not in TRANSLATIONAL_DOFS}
    assert max(rot.values()) < 0.05, {n: round(d, 4) for n, d in rot.items() if d >= 0.05}
    assert max(per_dof[n] for n in TRANSLATIONAL_DOFS) < 0.05e-3  # metres
    assert chunked.stitch_max_deg < 0.05
    np.testing.assert_allclose(res.marker_rms_m, serial.marker_rms_m, atol=1e-5)
    # the same files as a serial solve, and no chunk work left behind
    on_disk = read_mot(res.mot_path)
    np.testing.assert_allclose(on_disk.values, res.coordinates.values, atol=1e-6)
    errors = np.loadtxt(res.marker_errors_path, skiprows=7)
    assert errors.shape == (150, 4)
    np.testing.assert_array_equal(
        errors[:, 3], np.loadtxt(serial.marker_errors_path, skiprows=7)[:, 3]
    )
    assert sorted(p.name for p in (tmp_path / "chunked").iterdir()) == sorted(
        p.name for p in (tmp_path / "serial").iterdir()
    )
    assert res.log_path.read_text().count("--- chunk") == 3


@pytest.mark.slow
def test_a_subject_facing_away_is_solved_and_stitched(tmp_path: Path) -> None:
    model, model_path = _scaled_model(tmp_path)
    walk = _walk(120)
    heading = walk.values.copy()
    heading[:, walk.names.index("pelvis_rotation")] += 176.0  # turns on past 180 deg
    truth = Coordinates(walk.names, heading, walk.times)
    traj = marker_positions(model, truth, _MARKERS, 60.0)
    trial = MarkerTrajectories(ANATOMICAL_MARKERS + KEYPOINTS, traj.positions, 60.0, traj.times)
    cfg = IKConfig(opensim_log_level="error")

    serial = run_ik(model_path, trial, tmp_path / "serial", name="away", config=cfg)
    one = ChunkConfig(overlap_frames=1)
    chunked = run_ik_chunked(
        model_path, trial, tmp_path / "chunked", name="away", config=cfg, workers=3, chunks=one
    )
    assert chunked.spans[2][0] == 80
    # Started from the default heading, the last chunk's first frame (80) assembled into a
    # wrong minimum (75 mm RMS, a listed pelvis and the legs compensating) and stayed there.
    assert chunked.result.marker_rms_m.max() < 1e-4
    # and it lands in (-180, 180] deg, a whole turn from the serial solve's 182.9 deg
    diff = np.abs(chunked.result.coordinates.values - serial.coordinates.values).max()
    assert diff < 0.05
    assert chunked.stitch_max_deg < 0.05
