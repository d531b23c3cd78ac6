import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.calibration_import import cameras_from_opencap, load_opencap, load_toml
from pipeline.geometry_errors import CalibrationError
from tests.pipeline.scenes import DIST_TRUE, FLOOR, K_TRUE, H, W, make_camera


def test_toml_import(tmp_path: Path) -> None:
    cam = make_camera("cam1", (0.5, 1.2, -3.0), (0.0, 1.0, 0.0))
    rvec = cv2.Rodrigues(cam.R)[0].ravel()
    text = f"""
[cam_01]
name = "cam1"
size = [{W}.0, {H}.0]
matrix = {K_TRUE.tolist()}
distortions = {DIST_TRUE.tolist()}
rotation = {rvec.tolist()}
translation = {cam.t.tolist()}
fisheye = false

[metadata]
adjusted = false
error = 0.0
"""
    path = tmp_path / "Calib.toml"
    path.write_text(text)
    (same,) = load_toml(path, source_up="y")
    assert same.name == "cam1" and same.image_size == (W, H)
    np.testing.assert_allclose(same.R, cam.R, atol=1e-12)
    np.testing.assert_allclose(same.t, cam.t)
    (yup,) = load_toml(path)  # Pose2Sim Z-up: new (x, y, z) = old (y, z, x)
    np.testing.assert_allclose(yup.centre_m, cam.centre_m[[1, 2, 0]], atol=1e-12)
    path.write_text(text.replace("rotation =", "rotations ="))
    with pytest.raises(CalibrationError, match=r"'cam1'.*missing.*'rotation'"):
        load_toml(path)


def test_opencap_import(tmp_path: Path) -> None:
    truth = [
        make_camera("Cam0", (0.3, 1.6, -1.8), (0.3, 0, 0.2)),
        make_camera("Cam1", (-1.5, 1.5, -1.0), (0.3, 0, 0.2)),
    ]
    paths = []
    for cam in truth:
        params = {
            "intrinsicMat": cam.K.copy(),
            "distortion": cam.dist[None].copy(),
            "imageSize": np.array([[H], [W]], float),  # OpenCap stores (h, w)
            "rotation": cam.R @ FLOOR,  # board -> camera
            "translation": cam.t[:, None] * 1000.0,  # mm
            "rotation_EulerAngles": cv2.Rodrigues(cam.R @ FLOOR)[0],
        }
        (tmp_path / cam.name).mkdir()
        paths.append(tmp_path / cam.name / "cameraIntrinsicsExtrinsics.pickle")
        paths[-1].write_bytes(pickle.dumps(params))
    for cam, back in zip(truth, load_opencap(paths, placement="floor"), strict=True):
        assert back.name == cam.name and back.image_size == (W, H)
        np.testing.assert_allclose(back.R, cam.R, atol=1e-9)
        np.testing.assert_allclose(back.t, cam.t, atol=1e-9)
    with pytest.raises(CalibrationError, match=r"'Cam0'.*missing.*translation"):
        cameras_from_opencap({"Cam0": {"intrinsicMat": K_TRUE}}, "floor")
