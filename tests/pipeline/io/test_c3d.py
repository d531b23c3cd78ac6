"""C3D export (ezc3d), read back by a second, independent reader: the `c3d` package."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.io.c3d import MAX_FRAMES, C3dExportError, write_c3d
from pipeline.io.trc import read_trc, write_trc
from pipeline.markers import KEYPOINTS
from pipeline.trajectories import MarkerTrajectories
from tests.c3d_reader import read_back, screen_axis

NAMES = ("r.ASIS_study", "L.ASIS_study", "r_knee_study", "Neck", "RBigToe")


def _traj(n_frames: int = 40, start_s: float = 0.0) -> MarkerTrajectories:
    rng = np.random.default_rng(3)
    # metres around a standing subject, Y up: up to 2 m high, a few metres across
    pos = rng.uniform([-2.0, 0.0, -2.0], [2.0, 2.0, 2.0], size=(n_frames, len(NAMES), 3))
    pos[5:9, 1] = np.nan  # a whole-marker gap
    pos[20, 3, 2] = np.nan  # one coordinate missing makes the point missing
    pos[:, 4] = np.nan  # a marker never seen
    return MarkerTrajectories.from_array(NAMES, pos, 60.0, start_s)


def test_second_reader_gets_labels_rate_points_and_gaps(tmp_path: Path) -> None:
    traj = _traj(start_s=0.5)
    labels, rate, start_s, points, residuals, units = read_back(write_c3d(tmp_path / "a.c3d", traj))
    assert labels == NAMES  # same order
    assert rate == 60.0 and units == "mm"
    assert start_s == pytest.approx(0.5)
    assert points.shape == traj.positions.shape
    missing = ~np.isfinite(traj.positions).all(axis=2)
    assert missing.sum() == 4 + 1 + traj.n_frames
    # gaps are invalid points (residual -1), not points at the origin
    np.testing.assert_array_equal(residuals < 0, missing)
    np.testing.assert_allclose(points[~missing] / 1000.0, traj.positions[~missing], atol=1e-6)


def test_world_frame_is_kept_y_up(tmp_path: Path) -> None:
    """No axis swap: the TRC's Y (up) is the C3D's Y, declared to viewers as the screen's."""
    pos = np.zeros((3, 1, 3))
    pos[:, 0] = [0.1, 1.7, -0.3]
    traj = MarkerTrajectories.from_array(["Head"], pos, 30.0)
    path = write_c3d(tmp_path / "head.c3d", traj)
    _, _, _, points, _, _ = read_back(path)
    np.testing.assert_allclose(points[:, 0], [[100.0, 1700.0, -300.0]] * 3, atol=1e-3)
    assert (screen_axis(path, "X"), screen_axis(path, "Y")) == ("+X", "+Y")


def test_a_trc_of_markers_and_keypoints_round_trips(tmp_path: Path) -> None:
    """A markers.trc as the enhancement step writes it (markers, then the 20 keypoints,
    NaN where unseen), through the file, then to C3D."""
    names = (*NAMES[:4], *KEYPOINTS)
    rng = np.random.default_rng(8)
    pos = rng.uniform([-1.0, 0.0, -1.0], [1.0, 1.9, 1.0], size=(90, len(names), 3))
    pos[30:45, names.index("RBigToe")] = np.nan
    trc = read_trc(
        write_trc(tmp_path / "markers.trc", MarkerTrajectories.from_array(names, pos, 60))
    )
    labels, rate, _, points, residuals, _ = read_back(write_c3d(tmp_path / "markers.c3d", trc))
    assert labels == trc.names and len(labels) == 24 and rate == trc.rate_hz
    seen = np.isfinite(trc.positions).all(axis=2)
    np.testing.assert_array_equal(residuals >= 0, seen)
    np.testing.assert_allclose(points[seen] / 1000.0, trc.positions[seen], atol=1e-6)


def test_rewriting_replaces_the_file(tmp_path: Path) -> None:
    path = tmp_path / "a.c3d"
    write_c3d(path, _traj(40))
    write_c3d(path, _traj(25))
    assert read_back(path)[3].shape[0] == 25
    assert [p.name for p in tmp_path.iterdir()] == ["a.c3d"]  # no temporary file left


@pytest.mark.parametrize(
    ("positions", "message"),
    [
        (np.zeros((0, 2, 3)), "no points"),
        (np.full((5, 2, 3), np.nan), "every point"),
    ],
)
def test_empty_input_is_a_typed_error(tmp_path: Path, positions: np.ndarray, message: str) -> None:
    traj = MarkerTrajectories.from_array(["a", "b"], positions, 60.0)
    with pytest.raises(C3dExportError, match=message):
        write_c3d(tmp_path / "a.c3d", traj)
    assert not (tmp_path / "a.c3d").exists()


def test_too_many_frames_is_refused_not_cut(tmp_path: Path) -> None:
    traj = MarkerTrajectories.from_array(["a"], np.ones((MAX_FRAMES + 1, 1, 3)), 120.0)
    with pytest.raises(C3dExportError, match="at most 65535"):
        write_c3d(tmp_path / "long.c3d", traj)


def test_unwritable_path_is_a_typed_error(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(C3dExportError, match="cannot write"):
        write_c3d(tmp_path / "file" / "a.c3d", _traj())
