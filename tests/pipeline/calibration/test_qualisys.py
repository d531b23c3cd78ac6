"""Qualisys .qca.txt import: the real Pose2Sim demo file, and fixtures in Qualisys's format."""

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.calibration.qualisys import load_qca
from pipeline.calibration.world_frame import ZUP_TO_YUP
from pipeline.errors import CalibrationError
from tests.pipeline.sample_data import demo_file
from tests.pipeline.scenes import look_at_up


def _pixels_by_hand(xml_camera: ET.Element, points_yup_m: np.ndarray) -> np.ndarray:
    """Project Y-up metre points with the file's own numbers, written out from the format:
    Z-up mm world, rotation rows to a y-up/z-back camera, intrinsics in 1/64 px."""
    tr = xml_camera.find("transform").attrib
    intr = {k: float(v) for k, v in xml_camera.find("intrinsic").attrib.items()}
    fov = xml_camera.find("fov_video").attrib
    rows = np.array([[float(tr[f"r{i}{j}"]) for j in (1, 2, 3)] for i in (1, 2, 3)])
    centre_mm = np.array([float(tr[a]) for a in "xyz"])
    zup_mm = points_yup_m @ ZUP_TO_YUP * 1000.0  # rows: ZUP_TO_YUP.T @ p
    q = (zup_mm - centre_mm) @ rows.T
    x, y = q[:, 0] / -q[:, 2], -q[:, 1] / -q[:, 2]
    k1, k2, p1, p2 = (
        intr[k] / 64
        for k in (
            "radialDistortion1",
            "radialDistortion2",
            "tangentalDistortion1",
            "tangentalDistortion2",
        )
    )
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    u = intr["focalLengthU"] / 64 * xd + intr["centerPointU"] / 64 - float(fov["left"])
    v = intr["focalLengthV"] / 64 * yd + intr["centerPointV"] / 64 - float(fov["top"])
    return np.stack([u, v], axis=1)


def test_pose2sim_demo_calibration() -> None:
    path = demo_file("Calib.qca.txt")
    cameras = load_qca(path)
    assert [c.name for c in cameras] == ["cam01", "cam02", "cam03", "cam04"]
    assert all(c.image_size == (1088, 1920) for c in cameras)
    # Cameras stand 1.7-2.1 m above the floor, around a capture volume near the origin.
    heights = [c.centre_m[1] for c in cameras]
    assert all(1.5 < h < 2.3 for h in heights), heights
    rng = np.random.default_rng(0)
    # A standing subject's volume: 1 m around the origin, floor to 1.9 m (Y up).
    pts = rng.uniform([-0.5, 0.0, -1.5], [0.5, 1.9, -0.5], (200, 3))
    xml_cams = ET.parse(path).getroot().findall("cameras/camera")
    for cam, xml_cam in zip(cameras, xml_cams, strict=True):
        uv = cam.project(pts)
        np.testing.assert_allclose(uv, _pixels_by_hand(xml_cam, pts), atol=1e-6)
        w, h = cam.image_size
        inside = (uv[:, 0] > 0) & (uv[:, 0] < w) & (uv[:, 1] > 0) & (uv[:, 1] < h)
        assert inside.mean() > 0.8, f"{cam.name} sees {inside.mean():.0%} of the volume"
    # Reprojection round trip: two cameras' pixels triangulate back to the points.
    a, b = cameras[0], cameras[2]
    ua, ub = a.undistort_points(a.project(pts)), b.undistort_points(b.project(pts))
    X = cv2.triangulatePoints(a.projection_matrix, b.projection_matrix, ua.T, ub.T)
    np.testing.assert_allclose((X[:3] / X[3]).T, pts, atol=1e-6)


def _qca_camera(serial: str, model: str, R_cv: np.ndarray, centre_mm: np.ndarray, fov) -> str:
    """A <camera> element as Qualisys writes it, from an OpenCV world->camera rotation in the
    Z-up world: Qualisys's rows are the half-turned (y up, z back) camera axes."""
    rows = np.diag([1.0, -1.0, -1.0]) @ R_cv
    r = " ".join(f'r{i + 1}{j + 1}="{float(rows[i, j])!r}"' for i in range(3) for j in range(3))
    left, top, right, bottom = fov
    x, y, z = (float(v) for v in centre_mm)
    return f"""
    <camera active="1" avg-residual="0.3" model="{model}" serial="{serial}" viewrotation="0">
      <fov_marker bottom="{bottom}" left="{left}" right="{right}" top="{top}"/>
      <fov_video bottom="{bottom}" left="{left}" right="{right}" top="{top}"/>
      <transform x="{x!r}" y="{y!r}" z="{z!r}" {r}/>
      <intrinsic focalLengthU="{900 * 64}" focalLengthV="{905 * 64}"
        centerPointU="{(470 + left) * 64}" centerPointV="{(280 + top) * 64}"
        radialDistortion1="{-0.1 * 64!r}" radialDistortion2="{0.05 * 64!r}" radialDistortion3="0"
        tangentalDistortion1="{0.001 * 64!r}" tangentalDistortion2="0" skew="0"/>
    </camera>"""


def test_qca_fixture_offsets_order_and_marker_cameras(tmp_path: Path) -> None:
    target = np.array([0.0, 0.0, 1000.0])
    truth = {
        "cam10": np.array([3000.0, 500.0, 1800.0]),
        "cam2": np.array([-2500.0, 2000.0, 1500.0]),
    }
    up, fov = np.array([0.0, 0.0, 1.0]), (16, 8, 16 + 959, 8 + 539)
    body = "".join(
        _qca_camera(s, "Miqus Video", look_at_up(c, target, up), c, fov) for s, c in truth.items()
    )
    body += _qca_camera("m1", "Miqus M3", np.eye(3), np.zeros(3), (0, 0, 1823, 1087))
    path = tmp_path / "session.qca.txt"
    path.write_text(f'<?xml version="1.0"?><calibration><cameras>{body}</cameras></calibration>')
    cameras = load_qca(path)
    assert [c.name for c in cameras] == ["cam2", "cam10"]  # natural order, no marker camera
    cam2 = cameras[0]
    assert cam2.image_size == (960, 540)
    np.testing.assert_allclose(cam2.K, [[900, 0, 470], [0, 905, 280], [0, 0, 1]])
    np.testing.assert_allclose(cam2.dist, [-0.1, 0.05, 0.001, 0.0, 0.0])
    np.testing.assert_allclose(cam2.centre_m, ZUP_TO_YUP @ truth["cam2"] / 1000, atol=1e-12)
    # The target, 1 m above the floor, is at the principal point and up is up in the image.
    for cam in cameras:
        uv = cam.project(np.array([[0.0, 1.0, 0.0], [0.0, 1.2, 0.0]]))
        np.testing.assert_allclose(uv[0], cam.K[:2, 2], atol=1e-6)
        assert uv[1, 1] < uv[0, 1]


def test_qca_errors_name_camera_and_attribute(tmp_path: Path) -> None:
    path = tmp_path / "bad.qca.txt"
    path.write_text("<calibration><cameras>")
    with pytest.raises(CalibrationError, match="invalid XML"):
        load_qca(path)
    cam = _qca_camera("c1", "none", np.eye(3), np.array([0, 0, -3000.0]), (0, 0, 99, 99))
    path.write_text(f"<calibration><cameras>{cam.replace('focalLengthV', 'fV')}</cameras>")
    path.write_text(path.read_text() + "</calibration>")
    with pytest.raises(CalibrationError, match=r"'c1'.*'focalLengthV'"):
        load_qca(path)
    marker = _qca_camera("m1", "Oqus 7+", np.eye(3), np.zeros(3), (0, 0, 9, 9))
    path.write_text(f"<calibration><cameras>{marker}</cameras></calibration>")
    with pytest.raises(CalibrationError, match="films video"):
        load_qca(path)
