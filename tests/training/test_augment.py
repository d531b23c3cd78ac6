"""Rotations, noise, swaps, dropouts and the runtime's normalization."""

import numpy as np

from pipeline.filtering.gaps import fill_short_gaps
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS, indices
from training.augment import (
    PARTS,
    AugmentConfig,
    add_noise,
    denormalize,
    drop_and_fill,
    fit_standardizer,
    make_batch,
    normalize,
    rotate,
    rotation_matrices,
    swap_left_right,
)

RNG = np.random.default_rng(0)


def _points(b: int = 8, t: int = 60, n: int = 20) -> np.ndarray:
    return RNG.normal(0.0, 0.4, (b, t, n, 3))


def test_rotations_are_proper_and_preserve_norms() -> None:
    ids = np.arange(16)
    r = rotation_matrices(ids, ids % 8, seed=3)
    np.testing.assert_allclose(
        r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)
    p = _points(16)
    q = rotate(p, r)
    assert q.shape == p.shape
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), np.linalg.norm(p, axis=-1), atol=1e-12)
    # pairwise distances (the body's shape) are kept
    d = lambda x: np.linalg.norm(x[:, :, :, None] - x[:, :, None], axis=-1)  # noqa: E731
    np.testing.assert_allclose(d(q), d(p), atol=1e-12)


def test_six_vertical_rotations_keep_height_and_two_are_3d() -> None:
    ids = np.zeros(8, dtype=int)
    r = rotation_matrices(ids, np.arange(8), seed=1)
    np.testing.assert_allclose(r[:6, 1], np.broadcast_to([0, 1, 0], (6, 3)), atol=1e-12)
    angles = np.degrees(np.arctan2(r[:6, 0, 2], r[:6, 0, 0]))
    np.testing.assert_allclose(np.diff(np.unwrap(angles, period=360)) % 360, 60.0, atol=1e-9)
    assert (np.abs(r[6:, 1, 1]) < 0.999).all()
    np.testing.assert_array_equal(r, rotation_matrices(ids, np.arange(8), seed=1))


def test_noise_std() -> None:
    p = np.zeros((64, 60, 20, 3))
    noisy = add_noise(p, 18.0, np.random.default_rng(1))
    assert abs(noisy.std() * 1e3 - 18.0) < 0.2 and abs(noisy.mean()) < 1e-3
    np.testing.assert_array_equal(add_noise(p, 0.0, RNG), p)


def test_swaps_exchange_sides_on_a_few_frames() -> None:
    p = _points(200)
    cfg = AugmentConfig(swap_prob=0.5, max_swap_frames=3)
    s = swap_left_right(p, np.random.default_rng(2), cfg)
    changed = (s != p).any(axis=(2, 3))  # (B, T)
    assert 0.3 < changed.any(axis=1).mean() < 0.7
    assert changed.sum(axis=1).max() <= 3
    b, t = np.argwhere(changed)[0]
    r, lft = KEYPOINTS.index("RWrist"), KEYPOINTS.index("LWrist")
    rk, lk = KEYPOINTS.index("RKnee"), KEYPOINTS.index("LKnee")
    swapped = (s[b, t, r] == p[b, t, lft]).all() or (s[b, t, rk] == p[b, t, lk]).all()
    assert swapped
    assert (s[:, :, KEYPOINTS.index("Neck")] == p[:, :, KEYPOINTS.index("Neck")]).all()


def test_dropouts_are_filled_as_the_runtime_fills() -> None:
    p = np.cumsum(RNG.normal(0, 0.01, (50, 60, 20, 3)), axis=1)
    cfg = AugmentConfig(dropout_prob=1.0, max_gap_frames=12)
    out = drop_and_fill(p, np.random.default_rng(4), cfg)
    assert np.isfinite(out).all()
    diff = (out != p).any(axis=3)  # (B, T, N)
    assert diff.any(axis=(1, 2)).all()  # every window had a gap
    b, j = np.argwhere(diff.any(axis=1))[0]
    frames = np.flatnonzero(diff[b, :, j])
    assert frames.size <= 12 and frames.min() > 0 and frames.max() < 59
    column = p[b, :, j].copy()
    column[frames.min() : frames.max() + 1] = np.nan
    np.testing.assert_allclose(out[b, :, j], fill_short_gaps(column, 12)[0])


def test_normalization_round_trip() -> None:
    kp, mk = _points(4), _points(4, n=43)
    h, m = np.array([1.6, 1.7, 1.8, 1.9]), np.array([60.0, 70, 80, 90])
    for part in PARTS.values():
        x, y = normalize(kp, mk, h, m, part)
        assert x.shape == (4, 60, part.n_inputs) and y.shape == (4, 60, part.n_outputs)
        np.testing.assert_allclose(x[:, :, -2], np.broadcast_to(h[:, None], (4, 60)))
        np.testing.assert_allclose(x[:, :, -1], np.broadcast_to(m[:, None], (4, 60)))
        back = denormalize(y, kp, h, len(part.responses))
        want = mk[:, :, indices(part.responses, ANATOMICAL_MARKERS)]
        np.testing.assert_allclose(back, want, atol=1e-12)
    # translation invariant: moving everything moves nothing in the features
    x1, y1 = normalize(kp + 3.0, mk + 3.0, h, m, PARTS["body"])
    x0, y0 = normalize(kp, mk, h, m, PARTS["body"])
    np.testing.assert_allclose(x1, x0, atol=1e-12)
    np.testing.assert_allclose(y1, y0, atol=1e-12)
    mean, std = fit_standardizer(x0)
    z = (x0 - mean) / std
    np.testing.assert_allclose(z.reshape(-1, z.shape[-1]).mean(axis=0)[:-2], 0.0, atol=1e-9)
    np.testing.assert_allclose(z * std + mean, x0, atol=1e-12)


def test_make_batch_is_seeded() -> None:
    kp, mk = _points(4), _points(4, n=43)
    h, m = np.full(4, 1.7), np.full(4, 70.0)
    ids, rot = np.arange(4), np.array([0, 3, 6, 7])
    a = make_batch(kp, mk, h, m, ids, rot, PARTS["arm"], AugmentConfig(), np.random.default_rng(9))
    b = make_batch(kp, mk, h, m, ids, rot, PARTS["arm"], AugmentConfig(), np.random.default_rng(9))
    np.testing.assert_array_equal(a.x, b.x)
    assert a.x.dtype == np.float32 and a.x.shape == (4, 60, 23) and a.y.shape == (4, 60, 24)
