"""From the re-solves' joint angles to one stated interval per DOF.

The measured spread of a DOF combines the leave-one-camera-out (jackknife) variance and the
resampled variance, per frame. What it cannot see is the error every re-solve shares: the
enhancer's and the model's (on synthetic truth, most of a run's error). So the stated 1-sigma
is ``q68 * sqrt(typical^2 + (spread_scale * measured)^2)``, with ``typical`` the DOF's usual
true RMSE, and ``spread_scale``, ``q68`` and ``q95`` fitted per class of rig (a camera pair,
or three cameras and more, whose errors differ) on synthetic sessions with known truth by
`markerflow bench uncertainty --fit` (calibration.json beside this module, which says what
it was fitted on). ``q68`` and ``q95`` put the true RMSE inside 1-sigma about 68% of the time
and inside the 95% bound about 95% of the time, on the sessions it was fitted on.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import PipelineError
from pipeline.metrics import angle_difference_deg

CALIBRATION_PATH = Path(__file__).with_name("calibration.json")
#: The classes of rig calibrated apart: by their fewest cameras.
RIG_CLASSES: dict[str, int] = {"pair": 2, "rig": 3}


def rig_class(n_cameras: int) -> str:
    """The calibration class of a rig of ``n_cameras`` re-solved cameras."""
    return "pair" if n_cameras < RIG_CLASSES["rig"] else "rig"


@dataclass(frozen=True)
class ClassCalibration:
    spread_scale: float
    q68: float
    q95: float


@dataclass(frozen=True)
class Calibration:
    version: str
    typical_deg: dict[str, float]
    default_typical_deg: float
    classes: dict[str, ClassCalibration]
    fitted_on: str

    def sigma(self, dof: str, measured_deg: np.ndarray | float, n_cameras: int) -> np.ndarray:
        """The stated 1-sigma (deg) of ``dof`` for a ``measured_deg`` spread."""
        c = self.classes[rig_class(n_cameras)]
        typical = self.typical_deg.get(dof, self.default_typical_deg)
        return c.q68 * np.hypot(typical, c.spread_scale * np.asarray(measured_deg))

    def bound95_per_sigma(self, n_cameras: int) -> float:
        c = self.classes[rig_class(n_cameras)]
        return c.q95 / c.q68

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": self.version,
            "typical_deg": self.typical_deg,
            "default_typical_deg": self.default_typical_deg,
            "classes": {
                k: {"spread_scale": c.spread_scale, "q68": c.q68, "q95": c.q95}
                for k, c in self.classes.items()
            },
            "fitted_on": self.fitted_on,
        }


def calibration_from_dict(doc: dict[str, Any]) -> Calibration:
    try:
        classes = {
            str(k): ClassCalibration(float(v["spread_scale"]), float(v["q68"]), float(v["q95"]))
            for k, v in doc["classes"].items()
        }
        if set(classes) != set(RIG_CLASSES):
            raise KeyError(f"classes {sorted(classes)} (need {sorted(RIG_CLASSES)})")
        return Calibration(
            version=str(doc["version"]),
            typical_deg={str(k): float(v) for k, v in doc["typical_deg"].items()},
            default_typical_deg=float(doc["default_typical_deg"]),
            classes=classes,
            fitted_on=str(doc.get("fitted_on", "")),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise PipelineError(
            f"uncertainty calibration: {exc!r} missing or wrong; refit it with "
            "`markerflow bench uncertainty --fit`"
        ) from None


@cache
def shipped_calibration() -> Calibration:
    return calibration_from_dict(json.loads(CALIBRATION_PATH.read_text()))


@dataclass(frozen=True)
class Spread:
    """Per DOF and frame of the subset, in degrees: the jackknife and the resampled standard
    deviations and the alternatives' RMS difference (the relabelled pair, the rig with the
    cameras the re-solves left out: one answer each, not samples; None where none was run),
    and each left-out camera's RMS effect over the DOFs."""

    dofs: tuple[str, ...]
    loo_deg: np.ndarray  # (F, D)
    resampled_deg: np.ndarray  # (F, D)
    camera_effect_deg: dict[str, float]
    alternatives_deg: np.ndarray | None = None  # (F, D)

    @property
    def measured_deg(self) -> np.ndarray:
        """``(F, D)`` the combined per-frame spread."""
        both = np.hypot(self.loo_deg, self.resampled_deg)
        return both if self.alternatives_deg is None else np.hypot(both, self.alternatives_deg)

    def per_dof(self) -> np.ndarray:
        """``(D,)`` RMS over frames of the combined spread."""
        return np.sqrt(np.nanmean(self.measured_deg**2, axis=0))


def spread(labels: Sequence[str], angles: np.ndarray, dofs: tuple[str, ...]) -> Spread:
    """``angles`` ``(V, F, D)`` deg of the variants ``labels`` (the first "baseline") ->
    their :class:`Spread`."""
    if not labels or labels[0] != "baseline":
        raise PipelineError("the first re-solve must be the baseline")
    base = angles[0]
    diffs = angle_difference_deg(angles, base[None])  # (V, F, D)
    loo = [i for i, name in enumerate(labels) if name.startswith("without:")]
    res = [i for i, name in enumerate(labels) if name.startswith("sample:")]
    zeros = np.zeros_like(base)
    loo_sd = zeros
    effect: dict[str, float] = {}
    if loo:
        d = diffs[loo]
        n = len(loo)
        centred = d - np.nanmean(d, axis=0, keepdims=True)
        loo_sd = np.sqrt((n - 1) / n * np.nansum(centred**2, axis=0))
        for i in loo:
            effect[labels[i].removeprefix("without:")] = float(np.sqrt(np.nanmean(diffs[i] ** 2)))
    res_sd = np.sqrt(np.nanmean(diffs[res] ** 2, axis=0)) if res else zeros
    # An alternative is one other answer, not a sample: its whole difference counts.
    alt = [i for i, name in enumerate(labels) if name == "relabel" or name.startswith("with:")]
    alt_d = np.sqrt(np.nanmean(diffs[alt] ** 2, axis=0)) if alt else None
    return Spread(dofs, loo_sd, res_sd, effect, alt_d)


def intervals(s: Spread, calibration: Calibration, n_cameras: int) -> dict[str, dict[str, float]]:
    """Per DOF: the stated 1-sigma and 95% bound of the trial's RMSE (deg), and what they
    came from, for a rig of ``n_cameras`` re-solved cameras."""
    out = {}
    measured = s.per_dof()
    loo = np.sqrt(np.nanmean(s.loo_deg**2, axis=0))
    res = np.sqrt(np.nanmean(s.resampled_deg**2, axis=0))
    alt = np.zeros_like(res)
    if s.alternatives_deg is not None:
        alt = np.sqrt(np.nanmean(s.alternatives_deg**2, axis=0))
    per_sigma = calibration.bound95_per_sigma(n_cameras)
    for j, dof in enumerate(s.dofs):
        sigma = float(calibration.sigma(dof, measured[j], n_cameras))
        out[dof] = {
            "sigma_deg": sigma,
            "bound95_deg": sigma * per_sigma,
            "measured_deg": float(measured[j]),
            "leave_one_out_deg": float(loo[j]),
            "resampled_deg": float(res[j]),
            "alternatives_deg": float(alt[j]),
        }
    return out


def sigma_series(s: Spread, calibration: Calibration, n_cameras: int) -> dict[str, list[float]]:
    """Per DOF, the stated 1-sigma on each frame of the subset (deg, 0.01 deg)."""
    measured = s.measured_deg
    return {
        dof: [round(float(v), 2) for v in calibration.sigma(dof, measured[:, j], n_cameras)]
        for j, dof in enumerate(s.dofs)
    }
