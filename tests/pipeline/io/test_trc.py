from pathlib import Path

import numpy as np
import opensim
import pytest

from pipeline.errors import TrcFormatError
from pipeline.io.trc import read_trc, write_trc
from pipeline.trajectories import MarkerTrajectories


def _traj(n_frames: int = 7) -> MarkerTrajectories:
    pos = np.random.default_rng(1).normal(size=(n_frames, 3, 3))
    pos[2, 1] = np.nan
    return MarkerTrajectories.from_array(["Neck", "r.ASIS_study", "LHip"], pos, 60.0, 0.5)


@pytest.mark.parametrize("units", ["m", "mm"])
def test_round_trip(tmp_path: Path, units: str) -> None:
    traj = _traj()
    back = read_trc(write_trc(tmp_path / "a.trc", traj, units=units))
    assert back.names == traj.names
    assert back.rate_hz == 60.0
    np.testing.assert_allclose(back.times, traj.times, atol=1e-6)
    np.testing.assert_allclose(back.positions, traj.positions, atol=2e-6, equal_nan=True)
    assert np.isnan(back.positions[2, 1]).all()


def test_opensim_reads_what_we_write(tmp_path: Path) -> None:
    traj = _traj()
    path = write_trc(tmp_path / "a.trc", traj, units="mm")
    table = opensim.TimeSeriesTableVec3(str(path))
    assert table.getNumRows() == traj.n_frames
    assert tuple(table.getColumnLabels()) == traj.names
    assert table.getTableMetaDataAsString("Units") == "mm"
    row = table.getRowAtIndex(3)
    np.testing.assert_allclose(
        [row[0][i] for i in range(3)], traj.positions[3, 0] * 1000, atol=1e-3
    )
    assert np.isnan(table.getRowAtIndex(2)[1][0])


def test_rejects_non_trc(tmp_path: Path) -> None:
    bad = tmp_path / "bad.trc"
    bad.write_text("hello\n")
    with pytest.raises(TrcFormatError, match="not a .trc"):
        read_trc(bad)


def test_rejects_bad_units(tmp_path: Path) -> None:
    with pytest.raises(TrcFormatError, match="units"):
        write_trc(tmp_path / "a.trc", _traj(), units="inch")


def test_rejects_garbage_numbers(tmp_path: Path) -> None:
    path = write_trc(tmp_path / "a.trc", _traj())
    text = path.read_text().splitlines()
    text[7] = text[7].replace("\t", "\tabc", 3)
    path.write_text("\n".join(text))
    with pytest.raises(TrcFormatError, match=":8"):
        read_trc(path)
