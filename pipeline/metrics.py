"""Joint-kinematics error metrics, as in Falisse et al. Table II."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import InsufficientDataError
from pipeline.markers import ROTATIONAL_DOFS, TRANSLATIONAL_DOFS
from pipeline.trajectories import Coordinates


@dataclass(frozen=True)
class KinematicError:
    """Per-DOF RMSE (degrees for rotations, mm for translations) and their summaries."""

    rot_rmse_deg: dict[str, float]
    trans_rmse_mm: dict[str, float]

    @property
    def rot_mean_deg(self) -> float:
        return float(np.mean(list(self.rot_rmse_deg.values())))

    @property
    def rot_max_deg(self) -> float:
        return float(np.max(list(self.rot_rmse_deg.values())))

    @property
    def trans_mean_mm(self) -> float:
        return float(np.mean(list(self.trans_rmse_mm.values())))

    def summary(self) -> dict[str, float]:
        return {
            "rot_mean_deg": self.rot_mean_deg,
            "rot_max_deg": self.rot_max_deg,
            "trans_mean_mm": self.trans_mean_mm,
        }


def angle_difference_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a - b`` wrapped to [-180, 180): a turn of 359° is 1° away from 0°."""
    return (a - b + 180.0) % 360.0 - 180.0


def _on_times(coords: Coordinates, name: str, times: np.ndarray) -> np.ndarray:
    values = coords.column(name)
    if coords.times.shape == times.shape and np.allclose(coords.times, times, atol=1e-6):
        return values
    # Unwrap before interpolating so a ±180° crossing is not averaged through zero.
    unwrapped = np.degrees(np.unwrap(np.radians(values))) if name in ROTATIONAL_DOFS else values
    return np.interp(times, coords.times, unwrapped, left=np.nan, right=np.nan)


def kinematic_error(
    truth: Coordinates,
    estimate: Coordinates,
    rotations: tuple[str, ...] = ROTATIONAL_DOFS,
    translations: tuple[str, ...] = TRANSLATIONAL_DOFS,
) -> KinematicError:
    """RMSE of ``estimate`` against ``truth`` over their common, finite frames."""
    rot: dict[str, float] = {}
    trans: dict[str, float] = {}
    for name in rotations + translations:
        est = _on_times(estimate, name, truth.times)
        ref = truth.column(name)
        if name in rotations:
            diff = angle_difference_deg(est, ref)
        else:
            diff = (est - ref) * 1000.0
        ok = np.isfinite(diff)
        if ok.sum() < 2:
            raise InsufficientDataError(
                f"{name}: fewer than 2 frames where both truth and estimate are defined"
            )
        value = float(np.sqrt(np.mean(diff[ok] ** 2)))
        (rot if name in rotations else trans)[name] = value
    return KinematicError(rot, trans)
