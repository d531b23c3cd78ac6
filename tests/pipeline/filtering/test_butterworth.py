import numpy as np
import pytest

from pipeline.errors import FilteringError, InputShapeError
from pipeline.filtering.butterworth import Gap, Segment, filter_trajectories
from pipeline.stage_configs import FilterConfig

RATE_HZ = 100.0


def sines(freq_hz: float, T: int = 400, M: int = 2, amp_m: float = 0.1) -> np.ndarray:
    t = np.arange(T) / RATE_HZ
    wave = amp_m * np.sin(2 * np.pi * freq_hz * t)
    return np.broadcast_to(wave[:, None, None], (T, M, 3)).copy() + np.arange(3) * 0.5


def test_sine_below_cutoff_passes() -> None:
    x = sines(2.0)
    result = filter_trajectories(x, RATE_HZ, FilterConfig(cutoff_hz=12.0))
    assert result.positions.shape == x.shape
    assert np.abs(result.positions - x).max() < 0.002 * 0.1 * 10  # < 2 mm on a 10 cm sine
    assert np.abs(result.positions[50:-50] - x[50:-50]).max() < 2e-4
    assert result.gaps == [] and result.unfiltered == [] and not result.cutoff_clipped


def test_noise_above_cutoff_is_attenuated() -> None:
    rng = np.random.default_rng(0)
    clean = sines(1.0, T=1000)
    hf = 0.01 * np.sin(2 * np.pi * 30.0 * np.arange(1000) / RATE_HZ)[:, None, None]
    noise = rng.normal(0.0, 0.005, clean.shape)
    out = filter_trajectories(clean + hf + noise, RATE_HZ).positions
    residual = out - clean
    assert residual[100:-100].std() < 0.35 * (hf + noise)[100:-100].std()
    # 30 Hz through an effective 4th-order 12 Hz filter: (1 + 2.5^4)^-1 = 0.025 gain
    hf_left = filter_trajectories(clean + hf, RATE_HZ).positions - clean
    assert np.abs(hf_left[100:-100]).max() < 0.04 * 0.01


def test_gain_at_cutoff_is_minus_6_db() -> None:
    """The documented meaning of order=4: butter(2) run forwards and backwards."""
    x = sines(12.0, T=2000) - np.arange(3) * 0.5
    out = filter_trajectories(x, RATE_HZ, FilterConfig(cutoff_hz=12.0, order=4)).positions
    gain = np.abs(out[500:-500]).max() / 0.1
    assert gain == pytest.approx(0.5, abs=0.01)


def test_short_gaps_filled_long_gaps_kept_and_reported() -> None:
    x = sines(1.0)
    holed = x.copy()
    holed[100:110, 0] = np.nan  # 0.1 s: filled
    holed[200:260, 0] = np.nan  # 0.6 s: kept
    holed[:5, 1, 2] = np.nan  # touches the start: kept, whole point missing
    result = filter_trajectories(holed, RATE_HZ, FilterConfig(max_gap_s=0.2))
    assert result.gaps == [Gap(0, 100, 110, True), Gap(0, 200, 260, False), Gap(1, 0, 5, False)]
    assert np.abs(result.positions[100:110, 0] - x[100:110, 0]).max() < 0.002
    assert np.isnan(result.positions[200:260, 0]).all()
    assert np.isnan(result.positions[:5, 1]).all()  # the valid x, y of a partial point too
    assert np.isfinite(result.positions[5:, 1]).all()
    assert isinstance(result.gaps[0], tuple) and result.gaps[0].filled


@pytest.mark.parametrize("method", ["pchip", "cubic"])
def test_gap_fill_methods(method: str) -> None:
    x = sines(1.0)
    holed = x.copy()
    holed[150:165, 1] = np.nan
    out = filter_trajectories(holed, RATE_HZ, FilterConfig(method=method)).positions  # type: ignore[arg-type]
    assert np.abs(out[150:165, 1] - x[150:165, 1]).max() < 0.003


def test_segments_too_short_to_filter_are_left_and_reported() -> None:
    x = sines(1.0)
    holed = x.copy()
    holed[100:200, 0] = np.nan
    holed[205:300, 0] = np.nan  # leaves frames 200..204 alone between two long gaps
    result = filter_trajectories(holed, RATE_HZ)
    assert result.unfiltered == [Segment(0, 200, 205)]
    np.testing.assert_array_equal(result.positions[200:205, 0], holed[200:205, 0])
    assert np.abs(result.positions[300:, 0] - x[300:, 0])[30:-30].max() < 2e-4  # filtered


def test_cutoff_clipped_below_nyquist() -> None:
    x = sines(1.0, T=100)
    result = filter_trajectories(x, 20.0, FilterConfig(cutoff_hz=12.0))
    assert result.cutoff_clipped and result.cutoff_hz == pytest.approx(9.9)
    assert result.config.cutoff_hz == 12.0


def test_bad_input() -> None:
    with pytest.raises(InputShapeError, match=r"\(T, M, 3\)"):
        filter_trajectories(np.zeros((10, 3)), RATE_HZ)
    with pytest.raises(InputShapeError):
        filter_trajectories(np.zeros((10, 2, 2)), RATE_HZ)
    with pytest.raises(FilteringError, match="rate_hz"):
        filter_trajectories(np.zeros((10, 2, 3)), 0.0)
    with pytest.raises(FilteringError, match="inf"):
        filter_trajectories(np.full((10, 2, 3), np.inf), RATE_HZ)
    with pytest.raises(FilteringError, match="even"):
        FilterConfig(order=3)
    with pytest.raises(FilteringError, match="cutoff_hz"):
        FilterConfig(cutoff_hz=0.0)
    with pytest.raises(FilteringError, match="method"):
        FilterConfig(method="linear")  # type: ignore[arg-type]
