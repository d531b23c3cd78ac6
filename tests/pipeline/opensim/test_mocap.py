"""C3D -> coordinates: a synthetic C3D (markers rendered on a known motion) round-trips."""

from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import MocapError
from pipeline.metrics import kinematic_error
from pipeline.opensim.mocap import c3d_to_coordinates, markerset_path, read_c3d, resample
from pipeline.opensim.model import add_markers, load_model, marker_positions, scale_uniformly
from pipeline.opensim.setup import markerset_files
from pipeline.synthetic.motion_types import COORDINATES
from pipeline.synthetic.motions import generate_motion
from pipeline.trajectories import Coordinates, MarkerTrajectories

ezc3d = pytest.importorskip("ezc3d")
RATE = 120.0


def _cmu_names() -> list[str]:
    ms = osim.MarkerSet(str(markerset_path("cmu")))
    return [ms.get(i).getName() for i in range(ms.getSize())]


def _truth() -> Coordinates:
    """Standing still for 1 s, then 2 s of squatting: a static window, then motion."""
    still = generate_motion("static", 1.0, RATE, 3).coordinates.values
    move = generate_motion("squat", 2.0, RATE, 3).coordinates.values
    values = np.concatenate([still, move[1:]])
    return Coordinates(COORDINATES, values, np.arange(len(values)) / RATE)


def _write_c3d(
    path: Path, traj: MarkerTrajectories, prefix: str = "Sub:", gaps: bool = True
) -> Path:
    pos = traj.positions * 1000.0  # m -> mm
    pts = np.zeros((4, len(traj.names), traj.n_frames))
    pts[0], pts[1], pts[2] = pos[:, :, 2].T, pos[:, :, 0].T, pos[:, :, 1].T  # Y-up -> Z-up
    if gaps:
        pts[:3, traj.names.index("LBHD"), 200:208] = 0.0  # a gap stored as zeros
        pts[:3, traj.names.index("RTHI"), 300:304] = np.nan  # and one as NaN
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [traj.rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(prefix + n for n in traj.names)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["data"]["points"] = pts
    c.write(str(path))
    return path


@pytest.fixture(scope="module")
def synthetic_c3d(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, Coordinates, MarkerTrajectories]:
    model = load_model(markerset_files("lstm").model)
    add_markers(model, markerset_path("cmu"))
    scale_uniformly(model, 1.05)
    truth = _truth()
    traj = marker_positions(model, truth, _cmu_names(), RATE)
    path = _write_c3d(tmp_path_factory.mktemp("c3d") / "synthetic.c3d", traj)
    return path, truth, traj


def test_reading_converts_units_axes_labels_and_gaps(synthetic_c3d) -> None:
    path, _, traj = synthetic_c3d
    got = read_c3d(path)
    assert got.names == traj.names and got.rate_hz == RATE  # "Sub:" prefixes stripped
    lbhd, rthi = got.names.index("LBHD"), got.names.index("RTHI")
    assert np.isnan(got.positions[200:208, lbhd]).all()
    assert np.isnan(got.positions[300:304, rthi]).all()
    ok = np.isfinite(got.positions).all(axis=2)
    np.testing.assert_allclose(got.positions[ok], traj.positions[ok], atol=1e-6)
    half = resample(got, 60.0)
    assert half.n_frames == (got.n_frames - 1) // 2 + 1
    np.testing.assert_allclose(half.positions[10], got.positions[20], atol=1e-9)


def test_round_trip_recovers_the_motion(synthetic_c3d, tmp_path: Path) -> None:
    path, truth, _ = synthetic_c3d
    result = c3d_to_coordinates(path, tmp_path / "out", mot_path=tmp_path / "out.mot")
    assert result.mot_path is not None and result.mot_path.is_file()
    assert result.coordinates.values.shape[0] == 181  # 3 s at 60 Hz
    assert result.static_s[1] - result.static_s[0] == pytest.approx(0.5, abs=0.02)
    assert np.nanmedian(result.marker_rms_m) < 0.003
    half = Coordinates(truth.names, truth.values[::2], truth.times[::2])
    err = kinematic_error(half, result.coordinates)
    assert err.rot_mean_deg < 1.0 and err.rot_max_deg < 2.5  # degrees
    assert err.trans_mean_mm < 3.0
    for name in ("arm_flex_r", "elbow_flex_l"):
        rmse = np.sqrt(np.mean((result.coordinates.column(name) - half.column(name)) ** 2))
        assert rmse < 3.0, name


def test_wrong_marker_set_is_refused(tmp_path: Path) -> None:
    traj = MarkerTrajectories.from_array(["A", "B"], np.ones((5, 2, 3)), RATE)
    path = _write_c3d(tmp_path / "odd.c3d", traj, prefix="", gaps=False)
    with pytest.raises(MocapError, match="wrong marker set"):
        c3d_to_coordinates(path, tmp_path / "out")
    with pytest.raises(MocapError, match="no such"):
        read_c3d(tmp_path / "missing.c3d")
    with pytest.raises(MocapError, match="unknown mocap marker set"):
        markerset_path("nope")
