import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from pipeline.camera import Camera
from pipeline.errors import InputShapeError, SyncError
from pipeline.stage_configs import SyncConfig
from pipeline.sync.velocity import speed_signal, synchronize, trim_to_common_span

K_CAM = np.array([[1000.0, 0.0, 640.0], [0.0, 1000.0, 360.0], [0.0, 0.0, 1.0]])
#: A 15-point stick figure standing at the origin (metres, Y up).
SKELETON = np.array(
    [[0, 1.70, 0], [0, 1.50, 0], [-0.2, 1.45, 0], [0.2, 1.45, 0], [-0.25, 1.15, 0],
     [0.25, 1.15, 0], [-0.25, 0.90, 0], [0.25, 0.90, 0], [0, 1.0, 0], [-0.1, 0.95, 0],
     [0.1, 0.95, 0], [-0.1, 0.50, 0], [0.1, 0.50, 0], [-0.1, 0.08, 0], [0.1, 0.08, 0]]
)  # fmt: skip


def camera(name: str, angle_rad: float) -> Camera:
    centre = np.array([3.5 * np.sin(angle_rad), 1.3, 3.5 * np.cos(angle_rad)])
    z = (np.array([0.0, 1.0, 0.0]) - centre) / np.linalg.norm([0.0, 1.0, 0.0] - centre)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])
    return Camera(name, K_CAM, np.zeros(5), (1280, 720), R, -R @ centre)


def moving_skeleton(n_frames: int, seed: int = 0, still: bool = False) -> np.ndarray:
    """``(n_frames, 15, 3)``: a wandering root plus smooth, non-periodic limb motion."""
    rng = np.random.default_rng(seed)
    if still:
        return np.broadcast_to(SKELETON, (n_frames, 15, 3)).copy()
    root = gaussian_filter1d(np.cumsum(rng.normal(0, 0.02, (n_frames, 3)), axis=0), 4, axis=0)
    root[:, 1] = 0.0
    limbs = gaussian_filter1d(rng.normal(0, 0.6, (n_frames, 15, 3)), 3, axis=0)
    reach = np.abs(SKELETON[:, 1] - 1.0)[None, :, None]  # hands and feet move most
    return SKELETON + root[:, None, :] + limbs * reach


def views(
    world: np.ndarray, starts: list[int], length: int, noise_px: float = 0.5, seed: int = 1
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Camera ``c`` records true frames ``[starts[c], starts[c] + length)``."""
    rng = np.random.default_rng(seed)
    pts, confs = [], []
    for c, start in enumerate(starts):
        cam = camera(f"cam{c}", 0.8 * c - 0.6)
        seg = world[start : start + length]
        uv = cam.project(seg.reshape(-1, 3)).reshape(len(seg), 15, 2)
        uv += rng.normal(0, noise_px, uv.shape)
        conf = rng.uniform(0.5, 1.0, uv.shape[:2])
        conf[rng.random(conf.shape) < 0.03] = 0.1  # dropped detections
        pts.append(uv)
        confs.append(conf)
    return pts, confs


@pytest.mark.parametrize("starts", [[10, 3], [10, 14], [20, 13, 24]])
def test_recovers_known_offsets(starts: list[int]) -> None:
    world = moving_skeleton(400)
    pts, confs = views(world, starts, length=300)
    result = synchronize(pts, confs, SyncConfig(max_lag_frames=30))
    expected = tuple(starts[0] - s for s in starts)  # positive: started before camera 0
    assert result.offsets_frames == expected
    assert result.peak_correlation[0] == 1.0
    assert all(0.4 < p <= 1.0 for p in result.peak_correlation)
    assert all(m > 0.1 for m in result.peak_margin)


def test_trimming_gives_equal_lengths_of_the_same_instants() -> None:
    starts = [20, 13, 24]
    world = moving_skeleton(400)
    pts, confs = views(world, starts, length=300)
    result = synchronize(pts, confs)
    true_frames = [np.arange(s, s + 300) for s in starts]
    trimmed = trim_to_common_span(true_frames, result)
    assert len({len(t) for t in trimmed}) == 1 and len(trimmed[0]) == 300 - 11
    for t in trimmed[1:]:
        np.testing.assert_array_equal(t, trimmed[0])
    assert result.common_span == ((4, 293), (11, 300), (0, 289))
    trimmed_pts = trim_to_common_span(pts, result)
    assert [p.shape for p in trimmed_pts] == [(289, 15, 2)] * 3
    with pytest.raises(InputShapeError, match="camera 1 has 299 frames"):
        trim_to_common_span([pts[0], pts[1][:-1], pts[2]], result)


def test_flat_signal_raises() -> None:
    world = moving_skeleton(200, still=True)
    pts, confs = views(world, [0, 0], length=200, noise_px=0.0)
    with pytest.raises(SyncError, match="raise a hand quickly at the start"):
        synchronize(pts, confs, camera_names=["cam1", "cam2"])
    jitter_pts, jitter_confs = views(world, [0, 0], length=200, noise_px=0.5)
    with pytest.raises(SyncError, match="raise a hand"):  # only detector noise: no match
        synchronize(jitter_pts, jitter_confs)


def test_periodic_motion_is_ambiguous() -> None:
    t = np.arange(300)
    world = SKELETON + 0.3 * np.sin(2 * np.pi * t / 20)[:, None, None] * np.array([1.0, 0, 0])
    world[:, 4:8] += 0.2 * np.sin(2 * np.pi * t / 10)[:, None, None]
    pts, confs = views(world, [30, 25], length=250, noise_px=0.0)
    with pytest.raises(SyncError, match="ambiguous"):
        synchronize(pts, confs, SyncConfig(max_lag_frames=40))


def test_speed_signal_is_normalized_and_nan_robust() -> None:
    world = moving_skeleton(100)
    (near, far), (conf, _) = views(world, [0, 0], length=100, noise_px=0.0)
    sig = speed_signal(near, conf, 0.3)
    assert sig.shape == (100,) and np.isnan(sig[0]) and np.isfinite(sig[1:]).all()
    # the same motion seen twice as large gives the same normalized speed
    np.testing.assert_allclose(speed_signal(2 * near, conf, 0.3), sig, rtol=1e-12)
    near[5, 3] = np.nan  # a NaN keypoint is just missing
    assert np.isfinite(speed_signal(near, conf, 0.3)[1:]).all()
    conf_none = np.zeros_like(conf)
    assert np.isnan(speed_signal(near, conf_none, 0.3)).all()


def test_bad_input() -> None:
    world = moving_skeleton(100)
    pts, confs = views(world, [0, 0], length=100)
    with pytest.raises(InputShapeError, match=">= 2 cameras"):
        synchronize(pts[:1], confs[:1])
    with pytest.raises(InputShapeError, match="camera 1"):
        synchronize([pts[0], pts[1][..., :1]], confs)
    with pytest.raises(SyncError, match="max_lag_frames"):
        SyncConfig(max_lag_frames=0)
