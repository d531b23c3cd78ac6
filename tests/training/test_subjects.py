"""Training subjects: per-segment factors, uniform variants, rendering."""

import numpy as np

from pipeline.opensim.model import GENERIC_HEIGHT_M
from pipeline.synthetic.motions import generate_motion
from training.subjects import (
    ASYMMETRY,
    GLOBAL_RANGE,
    UNIFORM_SCALES,
    WIDTH_RANGE,
    base_factors,
    make_body_subject,
    render,
)


def test_factors_vary_per_segment_within_range() -> None:
    f = base_factors(4)
    lengths = np.array([v[1] for k, v in f.items() if k in ("femur_r", "tibia_r", "humerus_r")])
    assert np.ptp(lengths) > 0.005  # non-uniform
    lo = GLOBAL_RANGE[0] * WIDTH_RANGE[0] * (1 - ASYMMETRY)
    hi = GLOBAL_RANGE[1] * WIDTH_RANGE[1] * (1 + ASYMMETRY)
    assert all(lo <= x <= hi for v in f.values() for x in v)
    assert base_factors(4) == f and base_factors(5) != f


def test_uniform_variants_scale_height() -> None:
    heights = [make_body_subject(2, u).height_m for u in UNIFORM_SCALES]
    base = heights[2]
    np.testing.assert_allclose(heights, [base * u for u in UNIFORM_SCALES], rtol=2e-3)
    assert 0.85 * GENERIC_HEIGHT_M < base < 1.15 * GENERIC_HEIGHT_M


def test_render_shapes_and_bigger_subject_bigger_markers() -> None:
    coords = generate_motion("static", 0.5, 60.0, 1).coordinates
    small_kp, small_mk = render(make_body_subject(1, 0.9), coords)
    big_kp, big_mk = render(make_body_subject(1, 1.1), coords)
    assert small_kp.shape == (31, 20, 3) and small_mk.shape == (31, 43, 3)
    span = lambda p: np.ptp(p[:, :, 1])  # noqa: E731
    np.testing.assert_allclose(span(big_mk) / span(small_mk), 1.1 / 0.9, rtol=0.02)
