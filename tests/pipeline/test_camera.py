import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import Camera, load_cameras, save_cameras
from pipeline.errors import CalibrationError, InputShapeError
from tests.pipeline.scenes import DIST_TRUE, K_TRUE, H, W, make_camera


def test_camera_validation_names_camera_and_field() -> None:
    good = make_camera("cam1", (0, 1, -3), (0, 1, 0))
    with pytest.raises(CalibrationError, match=r"'cam1'.*'K'.*shape"):
        Camera("cam1", np.eye(2), DIST_TRUE, (W, H), good.R, good.t)
    with pytest.raises(CalibrationError, match=r"'cam1'.*'dist'.*4, 5, 8, 12, 14.*got 3"):
        Camera("cam1", K_TRUE, [0.1, 0.0, 0.0], (W, H), good.R, good.t)
    with pytest.raises(CalibrationError, match=r"'dist'.*got 6"):
        Camera("cam1", K_TRUE, np.zeros(6), (W, H), good.R, good.t)
    with pytest.raises(CalibrationError, match=r"'cam1'.*'R'.*rotation"):
        Camera("cam1", K_TRUE, DIST_TRUE, (W, H), 2 * good.R, good.t)
    with pytest.raises(CalibrationError, match=r"'cam1'.*'t'.*NaN"):
        Camera("cam1", K_TRUE, DIST_TRUE, (W, H), good.R, [0.0, np.nan, 1.0])
    with pytest.raises(CalibrationError, match=r"'image_size'"):
        Camera("cam1", K_TRUE, DIST_TRUE, (0, H), good.R, good.t)
    assert good.K.flags.writeable is False


def test_project_undistort_round_trip() -> None:
    cam = make_camera("cam1", (0.5, 1.2, -3.0), (0.0, 1.0, 0.0))
    rng = np.random.default_rng(0)
    pts = rng.uniform([-1.0, 0.0, -1.0], [1.0, 2.0, 1.0], (500, 3))
    uv = cam.project(pts)
    assert uv.shape == (500, 2)
    ideal = (cam.projection_matrix @ np.c_[pts, np.ones(500)].T).T
    ideal = ideal[:, :2] / ideal[:, 2:]
    np.testing.assert_allclose(cam.undistort_points(uv), ideal, atol=1e-6)
    assert np.abs(uv - ideal).max() > 5  # the distortion is not negligible
    np.testing.assert_allclose(cam.centre_m, [0.5, 1.2, -3.0], atol=1e-12)


def test_project_marks_missing_and_behind_camera_points() -> None:
    cam = make_camera("cam1", (0, 1, -3), (0, 1, 0))
    uv = cam.project(np.array([[0.0, 1.0, 0.0], [np.nan, 0, 0], [0.0, 1.0, -5.0]]))
    assert np.isfinite(uv[0]).all() and np.isnan(uv[1:]).all()
    assert np.isnan(cam.undistort_points(np.array([[np.nan, 1.0]]))).all()
    with pytest.raises(InputShapeError):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(InputShapeError):
        cam.undistort_points(np.zeros(4))


# --- files -------------------------------------------------------------------------------


def test_json_round_trip(tmp_path: Path) -> None:
    cams = [make_camera("cam1", (0, 1, -3), (0, 1, 0)), make_camera("cam2", (3, 1, 0), (0, 1, 0))]
    path = tmp_path / "calibration.json"
    save_cameras(path, cams)
    doc = json.loads(path.read_text())
    assert doc["format"] == "markerflow-calibration" and doc["version"] == 1
    assert set(doc["cameras"][0]) == {"name", "image_size", "K", "dist", "R", "t"}
    back = load_cameras(path)
    assert [c.name for c in back] == ["cam1", "cam2"]
    for a, b in zip(cams, back, strict=True):
        for field in ("K", "dist", "R", "t"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        assert a.image_size == b.image_size
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_json_validation_errors(tmp_path: Path) -> None:
    cam = make_camera("cam1", (0, 1, -3), (0, 1, 0))
    path = tmp_path / "c.json"
    save_cameras(path, [cam])
    doc = json.loads(path.read_text())
    del doc["cameras"][0]["R"]
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=r"c\.json.*'cam1'.*missing.*'R'"):
        load_cameras(path)
    doc["cameras"][0]["R"] = [[1, 0], [0, 1]]
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match=r"'cam1'.*'R'.*shape"):
        load_cameras(path)
    doc["version"] = 2
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationError, match="version 2"):
        load_cameras(path)
    with pytest.raises(CalibrationError, match="duplicate"):
        save_cameras(path, [cam, cam])


@pytest.mark.parametrize("count", [4, 5, 8, 12, 14])
def test_every_opencv_distortion_count(tmp_path: Path, count: int) -> None:
    """Each length OpenCV accepts projects, undistorts and round-trips through JSON."""
    base = make_camera("cam1", (0.5, 1.2, -3.0), (0.0, 1.0, 0.0))
    dist = np.zeros(count)
    dist[:4] = DIST_TRUE[:4]
    if count >= 8:
        dist[[4, 5, 6, 7]] = [0.01, 0.02, -0.01, 0.005]  # k3 and the rational k4-k6
    if count >= 12:
        dist[8:12] = [1e-3, -1e-3, 5e-4, 2e-4]  # thin prism s1-s4
    cam = Camera("cam1", K_TRUE, dist, (W, H), base.R, base.t)
    pts = np.random.default_rng(1).uniform([-1, 0, -1], [1, 2, 1], (100, 3))
    uv = cam.project(pts)
    ideal = (cam.projection_matrix @ np.c_[pts, np.ones(100)].T).T
    np.testing.assert_allclose(cam.undistort_points(uv), ideal[:, :2] / ideal[:, 2:], atol=1e-5)
    save_cameras(tmp_path / "c.json", [cam])
    (back,) = load_cameras(tmp_path / "c.json")
    assert back.dist.shape == (count,)
    np.testing.assert_allclose(back.project(pts), uv)
