import pickle
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.calibration.qualisys import load_qca
from pipeline.calibration.toml_import import (
    cameras_from_opencap,
    load_opencap,
    load_toml,
    read_toml,
)
from pipeline.errors import CalibrationError
from tests.pipeline.sample_data import demo_file
from tests.pipeline.scenes import DIST_TRUE, FLOOR, K_TRUE, H, W, look_at_up, make_camera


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
    (auto,) = load_toml(path)  # an upright camera in a Y-up world: auto finds Y up, metres
    np.testing.assert_allclose(auto.R, cam.R, atol=1e-12)
    (yup,) = load_toml(path, source_up="z")  # Pose2Sim Z-up: new (x, y, z) = old (y, z, x)
    np.testing.assert_allclose(yup.centre_m, cam.centre_m[[1, 2, 0]], atol=1e-12)
    path.write_text(text.replace("rotation =", "rotations ="))
    with pytest.raises(CalibrationError, match=r"'cam1'.*missing.*'rotation'"):
        load_toml(path)


#: A Y-up test volume (metres) a subject fills.
_VOLUME = ((-0.6, 0.0, -0.6), (0.6, 1.9, 0.6))


def _rig(up: np.ndarray, unit_per_m: float) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, rvec, tvec) of four upright cameras around the origin in a world whose up is
    ``up``, translations in the file's unit."""
    horizontal = [v for v in np.eye(3) if abs(v @ up) < 0.5]
    rig = []
    for i, (a, b) in enumerate([(3, 0.5), (-0.5, 3), (-3, -0.4), (0.4, -3.2)]):
        centre = a * horizontal[0] + b * horizontal[1] + 1.8 * up
        R = look_at_up(centre, 0.9 * up, up)
        rig.append((f"cam_{i}", cv2.Rodrigues(R)[0].ravel(), -R @ centre * unit_per_m))
    return rig


def _assert_reprojects(cameras, rig, dist, source_from_yup: np.ndarray, unit_per_m: float):
    """Our cameras project Y-up metre points where OpenCV puts the same points in the
    source's own frame and unit, with the file's own numbers."""
    pts = np.random.default_rng(2).uniform(*_VOLUME, (300, 3))
    src = pts @ source_from_yup.T * unit_per_m
    for cam, (name, rvec, tvec) in zip(cameras, rig, strict=True):
        assert cam.name == name
        want = cv2.projectPoints(src, rvec, tvec, K_TRUE, np.asarray(dist))[0].reshape(-1, 2)
        np.testing.assert_allclose(cam.project(pts), want, atol=1e-6)


#: Source-from-markerflow rotations of Pose2Sim's Z-up world and an anipose camera's Y-down.
_ZUP_FROM_YUP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_YDOWN_FROM_YUP = np.diag([1.0, -1.0, -1.0])


def test_pose2sim_toml_four_coefficients_z_up(tmp_path: Path) -> None:
    """Pose2Sim's own layout (its ``toml_write``): 4 distortions, Z up, metres."""
    rig = _rig(np.array([0.0, 0.0, 1.0]), 1.0)
    dist = [-0.12, 0.05, 0.001, -0.0005]
    sections = "".join(
        f'[{name}]\nname = "{name}"\nsize = [ {W}.0, {H}.0]\n'
        f"matrix = [ [ {K_TRUE[0, 0]}, 0.0, {K_TRUE[0, 2]}], [ 0.0, {K_TRUE[1, 1]}, "
        f"{K_TRUE[1, 2]}], [ 0.0, 0.0, 1.0]]\n"
        f"distortions = [ {dist[0]}, {dist[1]}, {dist[2]}, {dist[3]}]\n"
        f"rotation = [ {r[0]!r}, {r[1]!r}, {r[2]!r}]\n"
        f"translation = [ {t[0]!r}, {t[1]!r}, {t[2]!r}]\nfisheye = false\n\n"
        for name, r, t in ((n, r.tolist(), t.tolist()) for n, r, t in rig)
    )
    path = tmp_path / "Calib_board.toml"
    path.write_text(sections + "[metadata]\nadjusted = false\nerror = 0.0\n")
    imported = read_toml(path)
    assert (imported.layout, imported.up, imported.translation_to_m) == ("anipose", "z", 1.0)
    assert all(c.dist.shape == (4,) for c in imported.cameras)
    _assert_reprojects(imported.cameras, rig, dist, _ZUP_FROM_YUP, 1.0)


@pytest.mark.parametrize("count", [5, 8, 12, 14])
def test_anipose_freemocap_toml_mm_in_camera_frame(tmp_path: Path, count: int) -> None:
    """aniposelib's ``CameraGroup.dump`` (FreeMoCap's calibration too): integer sizes, mm from
    a board measured in mm, the world a Y-down camera frame; every OpenCV distortion count."""
    rig = _rig(np.array([0.0, -1.0, 0.0]), 1000.0)
    dist = np.zeros(count)
    dist[:5] = [-0.2, 0.07, 0.0008, -0.0004, 0.01]
    if count >= 8:
        dist[5:8] = [0.01, -0.02, 0.015]
    if count >= 12:
        dist[8:12] = [1e-3, -5e-4, 2e-4, 1e-4]
    sections = "".join(
        f'[{name}]\nname = "{name}"\nsize = [{W}, {H}]\nmatrix = {K_TRUE.tolist()}\n'
        f"distortions = {dist.tolist()}\nrotation = {r.tolist()}\n"
        f"translation = {t.tolist()}\n\n"
        for name, r, t in rig
    )
    path = tmp_path / "freemocap_camera_calibration.toml"
    path.write_text(sections + "[metadata]\nadjusted = true\nerror = 0.41\n")
    imported = read_toml(path)
    assert (imported.up, imported.translation_to_m) == ("-y", 1e-3)
    assert all(c.dist.shape == (count,) for c in imported.cameras)
    _assert_reprojects(imported.cameras, rig, dist, _YDOWN_FROM_YUP, 1000.0)
    explicit = load_toml(path, source_up="-y", translation_to_m=1e-3)
    np.testing.assert_allclose(explicit[1].t, imported.cameras[1].t)


def test_caliscope_camera_array_and_legacy_config(tmp_path: Path) -> None:
    """Caliscope's ``camera_array.toml`` ([cameras.N], Rodrigues) and its older
    ``config.toml`` ([cam_N] with port, a 3x3 rotation, other tables beside)."""
    rig = _rig(np.array([0.0, 0.0, 1.0]), 1.0)
    dist = [0.19, -0.25, 0.0028, -0.0052, 0.115]
    current = "".join(
        f"[cameras.{i}]\ncam_id = {i}\nrotation_count = 0\nerror = 0.19\nexposure = -7\n"
        f"grid_count = 24\nignore = false\nsize = [{W}, {H}]\nmatrix = {K_TRUE.tolist()}\n"
        f"distortions = {dist}\ntranslation = {t.tolist()}\nrotation = {r.tolist()}\n"
        "fisheye = false\n\n"
        for i, (_, r, t) in enumerate(rig)
    )
    current += f"[cameras.9]\ncam_id = 9\nsize = [{W}, {H}]\nignore = true\n"
    path = tmp_path / "camera_array.toml"
    path.write_text(current)
    imported = read_toml(path)
    assert (imported.layout, imported.up) == ("caliscope", "z")
    _assert_reprojects(imported.cameras, rig, dist, _ZUP_FROM_YUP, 1.0)

    legacy = "CreationDate = 2023-05-06T11:12:27.631355\nfps_recording = 24\n\n"
    legacy += "".join(
        f"[cam_{i}]\nport = {i}\nsize = [ {W}, {H},]\nrotation_count = 0\nerror = 0.19\n"
        f"matrix = {K_TRUE.tolist()}\ndistortions = {dist}\ntranslation = {t.tolist()}\n"
        f"rotation = {cv2.Rodrigues(r)[0].tolist()}\nexposure = -7.0\nignore = false\n\n"
        for i, (_, r, t) in enumerate(rig)
    )
    legacy += '[charuco]\ncolumns = 4\nrows = 5\nunits = "inch"\n'
    path = tmp_path / "config.toml"
    path.write_text(legacy)
    imported = read_toml(path)
    assert imported.layout == "caliscope"
    _assert_reprojects(imported.cameras, rig, dist, _ZUP_FROM_YUP, 1.0)


def test_pose2sim_toml_matches_the_demo_qualisys_file(tmp_path: Path) -> None:
    """The demo's calibration as Pose2Sim converts it (``calib_qca_fun``: Qualisys rotation
    rows half-turned about x, centre to translation, mm to m) and written with its
    ``toml_write``, imports to the same cameras as the .qca.txt itself."""
    root = ET.parse(demo_file("Calib.qca.txt")).getroot()
    sections = []
    for cam in root.findall("cameras/camera"):
        tr, intr = cam.find("transform").attrib, cam.find("intrinsic").attrib
        rows = np.array([[float(tr[f"r{i}{j}"]) for j in (1, 2, 3)] for i in (1, 2, 3)])
        R = np.diag([1.0, -1.0, -1.0]) @ rows
        t = -R @ np.array([float(tr[a]) for a in "xyz"]) / 1000
        r = cv2.Rodrigues(R)[0].ravel()
        f = {k: float(intr[k]) / 64 for k in intr if k[0] in "cfrt" and k != "focallength"}
        name = cam.get("serial")
        sections.append(
            f'[{name}]\nname = "{name}"\nsize = [ 1088.0, 1920.0]\n'
            f"matrix = [ [ {f['focalLengthU']}, 0.0, {f['centerPointU']}], [ 0.0, "
            f"{f['focalLengthV']}, {f['centerPointV']}], [ 0.0, 0.0, 1.0]]\n"
            f"distortions = [ {f['radialDistortion1']}, {f['radialDistortion2']}, "
            f"{f['tangentalDistortion1']}, {f['tangentalDistortion2']}]\n"
            f"rotation = [ {r[0]}, {r[1]}, {r[2]}]\ntranslation = [ {t[0]}, {t[1]}, {t[2]}]\n"
            "fisheye = false\n\n"
        )
    path = tmp_path / "Calib.toml"
    path.write_text("".join(sections) + "[metadata]\nadjusted = false\nerror = 0.0\n")
    from_toml = read_toml(path)
    assert from_toml.up == "z"
    pts = np.random.default_rng(3).uniform([-0.5, 0, -1.5], [0.5, 1.9, -0.5], (100, 3))
    for a, b in zip(from_toml.cameras, load_qca(demo_file("Calib.qca.txt")), strict=True):
        assert a.name == b.name
        np.testing.assert_allclose(a.project(pts), b.project(pts), atol=1e-6)


def test_toml_frame_errors(tmp_path: Path) -> None:
    rig = _rig(np.array([0.0, 0.0, 1.0]), 1.0)
    body = "".join(
        f"[{n}]\nsize = [{W}, {H}]\nmatrix = {K_TRUE.tolist()}\ndistortions = [0.0, 0, 0]\n"
        f"rotation = {r.tolist()}\ntranslation = {(t * 20).tolist()}\n"
        for n, r, t in rig
    )
    path = tmp_path / "c.toml"
    path.write_text(body)
    with pytest.raises(CalibrationError, match=r"'cam_0'.*'dist'.*got 3"):
        read_toml(path)
    path.write_text(body.replace("[0.0, 0, 0]", "[0.0, 0, 0, 0]"))
    with pytest.raises(CalibrationError, match="neither metres nor millimetres"):
        read_toml(path)
    assert read_toml(path, translation_to_m=0.05).translation_to_m == 0.05
    with pytest.raises(CalibrationError, match="source_up must be"):
        read_toml(path, source_up="x")  # type: ignore[arg-type]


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


def test_auto_up_refuses_a_sideways_world(tmp_path: Path) -> None:
    rig = _rig(np.array([1.0, 0.0, 0.0]), 1.0)  # X up: neither Y nor Z
    body = "".join(
        f"[{n}]\nsize = [{W}, {H}]\nmatrix = {K_TRUE.tolist()}\ndistortions = [0.0, 0, 0, 0]\n"
        f"rotation = {r.tolist()}\ntranslation = {t.tolist()}\n"
        for n, r, t in rig
    )
    path = tmp_path / "c.toml"
    path.write_text(body)
    with pytest.raises(CalibrationError, match="cannot tell the world's up axis"):
        read_toml(path)
    assert len(load_toml(path, source_up="y")) == 4
