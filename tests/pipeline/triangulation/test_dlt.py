import numpy as np
import pytest

from pipeline.camera import Camera
from pipeline.errors import InputShapeError, TriangulationError
from pipeline.triangulation.dlt import check_camera_spacing, solve_weighted_dlt, triangulate

K_CAM = np.array([[1000.0, 0.0, 640.0], [0.0, 1000.0, 360.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.12, 0.05, 0.0005, -0.0003, 0.0])


def ring_cameras(n: int, radius_m: float = 3.0) -> list[Camera]:
    """``n`` distorted cameras on a circle around the capture volume, looking at its centre."""
    cams = []
    for i, angle in enumerate(np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.3):
        centre = np.array([radius_m * np.sin(angle), 1.2 + 0.2 * i, radius_m * np.cos(angle)])
        z = (np.array([0.0, 1.0, 0.0]) - centre) / np.linalg.norm([0.0, 1.0, 0.0] - centre)
        x = np.cross(z, [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z])
        cams.append(Camera(f"cam{i}", K_CAM, DIST, (1280, 720), R, -R @ centre))
    return cams


def scene(
    n_cams: int, T: int = 30, K: int = 20, noise_px: float = 0.0, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Camera]]:
    rng = np.random.default_rng(seed)
    cams = ring_cameras(n_cams)
    X = rng.uniform([-0.5, 0.1, -0.5], [0.5, 1.9, 0.5], (T, K, 3))
    uv = np.stack([c.project(X.reshape(-1, 3)).reshape(T, K, 2) for c in cams])
    uv += rng.normal(0.0, noise_px, uv.shape)
    conf = rng.uniform(0.6, 1.0, uv.shape[:3])
    return X, uv, conf, cams


@pytest.mark.parametrize("n_cams", [2, 3, 4])
def test_exact_recovery_without_noise(n_cams: int) -> None:
    X, uv, conf, cams = scene(n_cams)
    result = triangulate(uv, conf, cams)
    assert result.points.shape == (30, 20, 3)
    assert result.reprojection_error_px.shape == result.n_views.shape == (30, 20)
    assert result.views_used.shape == (n_cams, 30, 20) and result.views_used.all()
    assert np.abs(result.points - X).max() < 1e-6
    assert np.nanmax(result.reprojection_error_px) < 1e-6
    assert (result.n_views == n_cams).all()


def test_one_pixel_noise_gives_millimetres() -> None:
    X, uv, conf, cams = scene(4, T=100, noise_px=1.0)
    result = triangulate(uv, conf, cams)
    err_mm = np.linalg.norm(result.points - X, axis=-1) * 1000
    # 1 px at 3 m and f = 1000 px is 3 mm; 4 views bring the median to ~3 mm (optimum 2.8)
    assert np.median(err_mm) < 4.0 and np.percentile(err_mm, 99) < 10.0
    assert 0.5 < np.median(result.reprojection_error_px) < 1.5


def test_low_confidence_view_is_dropped() -> None:
    X, uv, conf, cams = scene(3)
    uv[1] += 40.0  # garbage detections ...
    conf[1] = 0.1  # ... flagged by the detector
    result = triangulate(uv, conf, cams, min_confidence=0.3)
    assert not result.views_used[1].any() and (result.n_views == 2).all()
    assert np.abs(result.points - X).max() < 1e-6


def test_outlier_view_removed_with_three_cameras() -> None:
    X, uv, conf, cams = scene(3)
    uv[2, 5, 3] += [60.0, -40.0]  # a confident but wrong detection (left/right swap)
    uv[0, 7, 1] += [0.0, 80.0]
    result = triangulate(uv, conf, cams, max_reproj_px=10.0)
    assert not result.views_used[2, 5, 3] and not result.views_used[0, 7, 1]
    assert result.views_used.sum() == 3 * 30 * 20 - 2
    assert np.abs(result.points - X).max() < 1e-6
    kept = triangulate(uv, conf, cams, max_reproj_px=None)
    assert np.linalg.norm(kept.points[5, 3] - X[5, 3]) > 0.01  # without rejection it is off


def test_nan_where_fewer_than_two_views() -> None:
    X, uv, conf, cams = scene(3)
    uv[1:, 4, 2] = np.nan  # only camera 0 sees keypoint 2 in frame 4
    uv[0, 6, 0] = np.nan
    conf[2, 6, 0] = 0.0  # one NaN view + one low-confidence view
    result = triangulate(uv, conf, cams)
    for t, k in [(4, 2), (6, 0)]:
        assert np.isnan(result.points[t, k]).all() and np.isnan(result.reprojection_error_px[t, k])
        assert result.n_views[t, k] == 0 and not result.views_used[:, t, k].any()
    ok = np.ones((30, 20), bool)
    ok[4, 2] = ok[6, 0] = False
    assert np.abs(result.points[ok] - X[ok]).max() < 1e-6


def test_shape_errors() -> None:
    _, uv, conf, cams = scene(3, T=5, K=4)
    with pytest.raises(InputShapeError, match=r"\(C, T, K, 2\)"):
        triangulate(uv[..., :1], conf, cams)
    with pytest.raises(InputShapeError, match="confidence"):
        triangulate(uv, conf[:, :4], cams)
    with pytest.raises(InputShapeError, match="3 camera views.*2 cameras"):
        triangulate(uv, conf, cams[:2])
    with pytest.raises(TriangulationError, match="at least 2 cameras"):
        triangulate(uv[:1], conf[:1], cams[:1])


def test_outliers_in_a_long_trial_are_rejected() -> None:
    """600 frames, one view 50 px off on every 10th frame and 5th keypoint: those views are
    voted out and the points stay accurate. (Speed is measured by `markerflow bench speed`.)"""
    X, uv, conf, cams = scene(4, T=600, K=20, noise_px=1.0)
    uv[3, ::10, ::5] += 50.0
    result = triangulate(uv, conf, cams)
    assert result.points.shape == (600, 20, 3)
    assert not result.views_used[3, ::10, ::5].any() and (result.n_views < 4).sum() == 240
    assert np.nanmax(np.linalg.norm(result.points - X, axis=2)) < 0.02


def test_two_views_that_disagree_give_nan() -> None:
    """A wrong detection in one of only two views cannot be voted out: the point is dropped."""
    _, pts, conf, cams = scene(2)
    pts = pts.copy()
    pts[1, 0, 0] += 60.0  # one keypoint of one frame wrong by 60 px in camera 1
    tri = triangulate(pts, conf, cams, max_reproj_px=15.0)
    assert np.isnan(tri.points[0, 0]).all() and tri.n_views[0, 0] == 0
    assert np.isfinite(tri.points[0, 1:]).all() and np.isfinite(tri.points[1:]).all()
    kept = triangulate(pts, conf, cams, max_reproj_px=None)
    assert np.isfinite(kept.points[0, 0]).all() and kept.reprojection_error_px[0, 0] > 15.0


def test_two_cameras_at_one_place_are_named() -> None:
    X, uv, conf, cams = scene(3)
    twin = Camera("cam9", cams[0].K, cams[0].dist, cams[0].image_size, cams[0].R, cams[0].t)
    with pytest.raises(TriangulationError, match="cameras cam0 and cam9 are at the same place"):
        triangulate(uv, conf, [cams[0], twin, cams[2]])
    check_camera_spacing(cams)  # a real rig passes
    near = Camera("cam9", cams[0].K, cams[0].dist, (1280, 720), cams[0].R, cams[0].t + 0.004)
    with pytest.raises(TriangulationError, match=r"\(6\.9 mm apart"):
        check_camera_spacing([cams[0], near], "rig.toml")


def test_nothing_seen_twice_solves_to_nothing() -> None:
    """A camera that detected nobody leaves no DLT system: an empty answer, not a crash."""
    assert solve_weighted_dlt(np.zeros((0, 2, 2, 4)), np.zeros((0, 2))).shape == (0, 3)
    X, uv, conf, cams = scene(2)
    uv[1] = np.nan
    tri = triangulate(uv, conf, cams)
    assert np.isnan(tri.points).all() and (tri.n_views == 0).all()
