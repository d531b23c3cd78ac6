import numpy as np
import pytest

from pipeline.errors import InsufficientDataError
from pipeline.markers import ROTATIONAL_DOFS, TRANSLATIONAL_DOFS
from pipeline.metrics import angle_difference_deg, kinematic_error
from pipeline.trajectories import Coordinates

NAMES = ROTATIONAL_DOFS + TRANSLATIONAL_DOFS


def _coords(values: np.ndarray, times: np.ndarray | None = None) -> Coordinates:
    t = np.arange(values.shape[0]) / 60 if times is None else times
    return Coordinates(NAMES, values, t)


def test_wraps_angles() -> None:
    assert angle_difference_deg(np.array([359.0]), np.array([0.0]))[0] == pytest.approx(-1.0)
    assert angle_difference_deg(np.array([-179.0]), np.array([179.0]))[0] == pytest.approx(2.0)


def test_known_offsets() -> None:
    truth = np.zeros((100, len(NAMES)))
    est = truth.copy()
    est[:, NAMES.index("knee_angle_r")] = 3.0
    est[:, NAMES.index("pelvis_rotation")] = 360.0 + 1.0  # a full turn is no error
    est[:, NAMES.index("pelvis_tx")] = 0.010
    err = kinematic_error(_coords(truth), _coords(est))
    assert err.rot_rmse_deg["knee_angle_r"] == pytest.approx(3.0)
    assert err.rot_rmse_deg["pelvis_rotation"] == pytest.approx(1.0)
    assert err.rot_max_deg == pytest.approx(3.0)
    assert err.rot_mean_deg == pytest.approx(4.0 / 18)
    assert err.trans_rmse_mm["pelvis_tx"] == pytest.approx(10.0)
    assert err.trans_mean_mm == pytest.approx(10.0 / 3)


def test_resamples_and_skips_nan() -> None:
    t = np.arange(50) / 60
    truth = np.tile(t[:, None], (1, len(NAMES)))
    est_t = np.arange(0, 50, 2) / 60
    est = np.tile(est_t[:, None], (1, len(NAMES)))
    est[3] = np.nan
    err = kinematic_error(_coords(truth, t), _coords(est, est_t))
    assert err.rot_max_deg < 1e-9


def test_needs_overlap() -> None:
    truth = np.zeros((10, len(NAMES)))
    est = np.full((10, len(NAMES)), np.nan)
    with pytest.raises(InsufficientDataError, match="fewer than 2"):
        kinematic_error(_coords(truth), _coords(est))
