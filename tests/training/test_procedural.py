"""Procedural motions: bounded, smooth, deterministic, any orientation."""

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.synthetic.motion_types import COORDINATES
from training.procedural import LIMITS_DEG, ProceduralConfig, procedural_motion


def test_bounded_smooth_and_deterministic() -> None:
    for seed in range(12):
        c = procedural_motion(seed, ProceduralConfig(duration_s=4.0))
        assert c.values.shape == (241, len(COORDINATES)) and np.isfinite(c.values).all()
        for stem, (lo, hi, _) in LIMITS_DEG.items():
            for name in (f"{stem}_r", f"{stem}_l", stem):
                if name in COORDINATES:
                    v = c.column(name)
                    assert lo - 1e-9 <= v.min() and v.max() <= hi + 1e-9, name
        # smooth: no frame-to-frame jump above 30 deg at 60 Hz (1800 deg/s)
        assert np.abs(np.diff(c.values[:, 6:], axis=0)).max() < 30.0
    a, b = procedural_motion(5), procedural_motion(5)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.allclose(procedural_motion(6).values, a.values)


def test_pelvis_takes_any_orientation() -> None:
    ups = []
    for seed in range(40):
        c = procedural_motion(seed, ProceduralConfig(duration_s=2.0))
        zxy = c.values[:, :3]
        up = Rotation.from_euler("ZXY", zxy, degrees=True).apply([0.0, 1.0, 0.0])[:, 1]
        ups.append(up.mean())
    ups = np.array(ups)
    assert (ups > 0.8).any() and (np.abs(ups) < 0.3).any() and (ups < -0.8).any()
