import numpy as np
import pytest

from pipeline.errors import InputShapeError
from pipeline.pose.decoding import (
    decode_heatmaps,
    decode_simcc,
    flip_back_heatmaps,
    flip_back_simcc,
    heatmap_argmax,
    refine_dark,
    refine_quadratic,
    shift_last_axis,
)


def gaussian(shape: tuple[int, int], x: float, y: float, sigma: float = 2.0) -> np.ndarray:
    ys, xs = np.mgrid[: shape[0], : shape[1]]
    return np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * sigma**2)).astype(np.float32)


TRUE = np.array([[20.3, 15.7], [9.62, 40.45]])


def heatmaps() -> np.ndarray:
    return np.stack([gaussian((64, 48), x, y) for x, y in TRUE])[None]  # (1, 2, 64, 48)


def test_dark_beats_argmax_at_fractional_peaks() -> None:
    hm = heatmaps()
    locs, scores = heatmap_argmax(hm)
    err_argmax = np.linalg.norm(locs[0] - TRUE, axis=1)
    err_dark = np.linalg.norm(refine_dark(locs, hm)[0] - TRUE, axis=1)
    err_quad = np.linalg.norm(refine_quadratic(locs, hm)[0] - TRUE, axis=1)
    assert err_argmax.max() > 0.3
    assert err_dark.max() < 0.02  # heatmap pixels
    assert err_quad.max() < 0.15 and (err_quad < err_argmax).all()
    np.testing.assert_allclose(scores[0], 0.8, atol=0.2)


def test_decode_maps_to_input_pixels() -> None:
    out = decode_heatmaps(heatmaps(), (192, 256), "dark")
    np.testing.assert_allclose(out[0, :, :2], TRUE * 4, atol=0.1)
    assert out.shape == (1, 2, 3)
    with pytest.raises(InputShapeError):
        heatmap_argmax(np.zeros((2, 64, 48)))


def test_dark_leaves_border_and_flat_maps_alone() -> None:
    hm = np.zeros((1, 2, 16, 16), np.float32)
    hm[0, 0, 0, 0] = 1.0
    locs, _ = heatmap_argmax(hm)
    np.testing.assert_array_equal(refine_dark(locs, hm), locs)


def test_simcc_decode() -> None:
    x = np.zeros((1, 1, 384))
    y = np.zeros((1, 1, 512))
    x[0, 0, 101], y[0, 0, 300] = 0.9, 0.7
    np.testing.assert_allclose(decode_simcc(x, y, 2.0), [[[50.5, 150.0, 0.7]]])


def test_shift_last_axis() -> None:
    a = np.arange(5.0)
    np.testing.assert_allclose(shift_last_axis(a, 1.0), [0, 0, 1, 2, 3])
    np.testing.assert_allclose(shift_last_axis(a, 0.5), [0, 0.5, 1.5, 2.5, 3.5])


def test_flip_back_heatmaps_is_exact() -> None:
    # a keypoint at input x = 80.6 appears, in the flipped crop, at 191 - 80.6 in its partner
    w_in, stride, x_in, y_in = 192, 4, 80.6, 100.2
    flipped = np.zeros((1, 2, 64, 48), np.float32)
    flipped[0, 1] = gaussian((64, 48), (w_in - 1 - x_in) / stride, y_in / stride)
    back = flip_back_heatmaps(flipped, np.array([1, 0]), w_in)
    out = decode_heatmaps(back, (w_in, 256), "dark")
    np.testing.assert_allclose(out[0, 0, :2], [x_in, y_in], atol=0.15)


def test_flip_back_simcc_is_exact() -> None:
    w_in, r, x_in = 192, 2.0, 70.5
    fx = np.zeros((1, 2, 384))
    fx[0, 0, int((w_in - 1 - x_in) * r)] = 1.0
    fy = np.zeros((1, 2, 512))
    fy[0, 0, 10] = 1.0
    bx, by = flip_back_simcc(fx, fy, np.array([1, 0]), w_in)
    np.testing.assert_allclose(decode_simcc(bx, by, r)[0, 1], [x_in, 5.0, 1.0])
