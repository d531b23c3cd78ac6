import numpy as np
import pytest

from pipeline.filtering.gaps import fill_short_gaps, find_runs


def test_find_runs() -> None:
    mask = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert find_runs(mask) == [(0, 2), (4, 5), (6, 9)]
    assert find_runs(np.zeros(3, dtype=bool)) == []
    with pytest.raises(ValueError):
        find_runs(np.ones((2, 2), dtype=bool))


def test_fills_short_interior_gaps_only() -> None:
    t = np.linspace(0, 1, 50)
    x = np.stack([np.sin(2 * np.pi * t), t], axis=1)
    x[10:13, 0] = np.nan  # short: filled
    x[20:40, 0] = np.nan  # long: kept
    x[:2, 1] = np.nan  # touches the start: kept
    out, filled = fill_short_gaps(x, max_gap_frames=5)
    np.testing.assert_allclose(out[10:13, 0], np.sin(2 * np.pi * t[10:13]), atol=1e-3)
    pchip, _ = fill_short_gaps(x, max_gap_frames=5, method="pchip")
    assert np.nanmax(np.abs(pchip[10:13, 0] - np.sin(2 * np.pi * t[10:13]))) < 0.02
    assert np.isnan(out[20:40, 0]).all()
    assert np.isnan(out[:2, 1]).all()
    assert filled[10:13, 0].all() and filled.sum() == 3
