"""The spread of the re-solves and the stated intervals: jackknife and resampled spreads on
angles with a known scatter, the calibration's arithmetic, and a fit that hits its quantiles."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.uncertainty import coverage, fit
from pipeline.errors import PipelineError
from pipeline.uncertainty.intervals import (
    Calibration,
    ClassCalibration,
    calibration_from_dict,
    intervals,
    shipped_calibration,
    sigma_series,
    spread,
)

DOFS = ("knee_angle_r", "hip_flexion_r")


def _calibration(spread_scale: float = 2.0) -> Calibration:
    return Calibration(
        version="t",
        typical_deg={"knee_angle_r": 3.0},
        default_typical_deg=4.0,
        classes={
            "pair": ClassCalibration(spread_scale, q68=1.5, q95=3.0),
            "rig": ClassCalibration(spread_scale, q68=1.0, q95=1.5),
        },
        fitted_on="test",
    )


def test_the_jackknife_spread_of_leave_one_out_re_solves() -> None:
    rng = np.random.default_rng(0)
    n_cams, frames = 4, 50
    base = rng.normal(0, 10, (frames, 2))
    offsets = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])  # per left-out camera
    loo = base[None] + offsets[:, None]
    labels = ["baseline", *(f"without:cam{i}" for i in range(n_cams))]
    s = spread(labels, np.concatenate([base[None], loo]), DOFS)
    # Jackknife: (n-1)/n * sum (x_i - mean)^2 = 3/4 * 4 * 1 = 3 on the first DOF, 0 on the other.
    np.testing.assert_allclose(s.loo_deg[:, 0], np.sqrt(3.0))
    np.testing.assert_allclose(s.loo_deg[:, 1], 0.0, atol=1e-12)
    assert s.resampled_deg.max() == 0.0
    assert s.camera_effect_deg == pytest.approx(
        dict.fromkeys(("cam0", "cam1", "cam2", "cam3"), np.sqrt(0.5))
    )


def test_the_resampled_spread_is_the_rms_about_the_baseline_and_wraps_angles() -> None:
    base = np.full((3, 2), 179.0)
    samples = np.stack([base + 2.0, base - 2.0])  # 181 wraps to -179: still 2 deg away
    samples[..., 1] = base[..., 1]
    samples = (samples + 180.0) % 360.0 - 180.0
    s = spread(["baseline", "sample:0", "sample:1"], np.concatenate([base[None], samples]), DOFS)
    np.testing.assert_allclose(s.resampled_deg[:, 0], 2.0)
    np.testing.assert_allclose(s.per_dof(), [2.0, 0.0], atol=1e-12)


def test_the_first_re_solve_must_be_the_baseline() -> None:
    with pytest.raises(PipelineError, match="baseline"):
        spread(["sample:0"], np.zeros((1, 2, 2)), DOFS)


def test_stated_intervals_follow_the_calibration() -> None:
    cal = _calibration(spread_scale=2.0)
    base = np.zeros((4, 2))
    samples = np.stack([base + 1.0, base - 1.0])
    s = spread(["baseline", "sample:0", "sample:1"], np.concatenate([base[None], samples]), DOFS)
    pair = intervals(s, cal, 2)
    # knee: 1.5 * hypot(3, 2 * 1); hip (default typical 4): 1.5 * hypot(4, 2)
    assert pair["knee_angle_r"]["sigma_deg"] == pytest.approx(1.5 * np.hypot(3, 2))
    assert pair["hip_flexion_r"]["sigma_deg"] == pytest.approx(1.5 * np.hypot(4, 2))
    assert pair["knee_angle_r"]["bound95_deg"] == pytest.approx(
        2 * pair["knee_angle_r"]["sigma_deg"]
    )
    # Three cameras and more: the rig class's constants.
    rig = intervals(s, cal, 4)
    assert rig["knee_angle_r"]["sigma_deg"] == pytest.approx(np.hypot(3, 2))
    assert rig["knee_angle_r"]["bound95_deg"] == pytest.approx(1.5 * np.hypot(3, 2))
    series = sigma_series(s, cal, 2)
    assert series["knee_angle_r"] == [round(1.5 * np.hypot(3, 2), 2)] * 4


def test_the_shipped_calibration_loads_and_a_broken_one_names_the_fix() -> None:
    cal = shipped_calibration()
    assert all(c.q95 > c.q68 > 0 for c in cal.classes.values()) and cal.default_typical_deg > 0
    doc = cal.to_dict()
    assert calibration_from_dict(doc) == cal
    del doc["classes"]["pair"]
    with pytest.raises(PipelineError, match="bench uncertainty --fit"):
        calibration_from_dict(doc)


def test_a_fit_puts_the_truth_inside_its_quantiles() -> None:
    """Rows whose true RMSE scatters about a known function of the measured spread: the fitted
    intervals cover about 68% and 95% of held-out rows."""
    rng = np.random.default_rng(1)

    def rows(n: int) -> list[dict]:
        out = []
        for i in range(n):
            dof = DOFS[i % 2]
            n_cams = 2 + i % 3
            measured = float(rng.uniform(0.2, 3.0))
            true = float(np.hypot(3.0, 2.0 * measured) * rng.lognormal(0, 0.3))
            out.append(
                {
                    "cameras": n_cams,
                    "cameras_re_solved": n_cams,
                    "dof": dof,
                    "rmse_deg": true,
                    "measured_deg": measured,
                }
            )
        return out

    cal = fit(rows(1000), "test")  # enough rows to place the 95% quantile within a point
    held_out = rows(2000)
    for r in held_out:
        r["sigma_deg"] = float(cal.sigma(r["dof"], r["measured_deg"], r["cameras"]))
        r["bound95_deg"] = r["sigma_deg"] * cal.bound95_per_sigma(r["cameras"])
    cov = coverage(held_out)["all"]
    assert 0.62 < cov["coverage_68"] < 0.74 and 0.92 < cov["coverage_95"] < 0.975
    assert cov["bound95_over_rmse"] < 2.5


def test_the_relabelled_variant_adds_its_whole_difference_to_the_spread() -> None:
    base = np.zeros((4, 2))
    samples = np.stack([base + 1.0, base - 1.0])
    other = base.copy()
    other[:2, 0] = 20.0  # half the frames labelled the other way move the first DOF by 20
    labels = ["baseline", "sample:0", "sample:1", "relabel"]
    s = spread(labels, np.concatenate([base[None], samples, other[None]]), DOFS)
    np.testing.assert_allclose(s.alternatives_deg[:, 0], [20, 20, 0, 0])
    np.testing.assert_allclose(s.per_dof(), [np.sqrt((401 + 401 + 1 + 1) / 4), 1.0])
    out = intervals(s, _calibration(), 2)
    assert out["knee_angle_r"]["alternatives_deg"] == pytest.approx(np.sqrt(200))
    assert out["hip_flexion_r"]["alternatives_deg"] == 0.0
    without = spread(labels[:3], np.concatenate([base[None], samples]), DOFS)
    assert without.alternatives_deg is None
    assert intervals(without, _calibration(), 2)["knee_angle_r"]["alternatives_deg"] == 0.0
