from pathlib import Path

import numpy as np
import opensim
import pytest

from pipeline.errors import MotFormatError
from pipeline.io.mot import read_mot, write_mot
from pipeline.trajectories import Coordinates


def _coords() -> Coordinates:
    values = np.random.default_rng(2).normal(size=(9, 3)) * [30.0, 30.0, 0.5]
    return Coordinates(("hip_flexion_r", "knee_angle_r", "pelvis_tx"), values, np.arange(9) / 60)


def test_round_trip(tmp_path: Path) -> None:
    coords = _coords()
    back = read_mot(write_mot(tmp_path / "a.mot", coords))
    assert back.names == coords.names
    np.testing.assert_allclose(back.values, coords.values, atol=1e-7)
    np.testing.assert_allclose(back.times, coords.times, atol=1e-6)


def test_opensim_reads_what_we_write(tmp_path: Path) -> None:
    coords = _coords()
    table = opensim.TimeSeriesTable(str(write_mot(tmp_path / "a.mot", coords)))
    assert table.getNumRows() == 9
    assert tuple(table.getColumnLabels()) == coords.names
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    col = table.getDependentColumn("knee_angle_r")
    np.testing.assert_allclose([col[i] for i in range(9)], coords.column("knee_angle_r"), atol=1e-6)


def test_radians_are_converted(tmp_path: Path) -> None:
    path = tmp_path / "r.sto"
    path.write_text(
        "Coordinates\nversion=1\nnRows=1\nnColumns=3\ninDegrees=no\nendheader\n"
        "time\tknee_angle_r\tpelvis_ty\n0.0\t1.0\t0.9\n"
    )
    coords = read_mot(path)
    assert coords.column("knee_angle_r")[0] == pytest.approx(np.degrees(1.0))
    assert coords.column("pelvis_ty")[0] == pytest.approx(0.9)


def test_rejects_missing_header(tmp_path: Path) -> None:
    path = tmp_path / "bad.mot"
    path.write_text("time\ta\n0\t1\n")
    with pytest.raises(MotFormatError, match="endheader"):
        read_mot(path)
