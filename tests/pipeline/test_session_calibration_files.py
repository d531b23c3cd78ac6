"""A session.json may name another tool's calibration file directly."""

import json
import shutil
from pathlib import Path

import pytest

from pipeline.errors import SessionError
from pipeline.session import load_session
from tests.pipeline.sample_data import demo_file


def _session(root: Path, calibration: str, cameras: list[str]) -> Path:
    videos = {}
    for cam in cameras:
        (root / f"{cam}.mp4").write_bytes(b"x")
        videos[cam] = f"{cam}.mp4"
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": 1.7, "mass_kg": 70.0},
        "calibration": calibration,
        "trials": [
            {"name": "static", "kind": "static", "videos": videos},
            {"name": "walk", "kind": "dynamic", "videos": videos},
        ],
    }
    (root / "session.json").write_text(json.dumps(doc))
    return root


def test_session_names_a_qualisys_file(tmp_path: Path) -> None:
    shutil.copy(demo_file("Calib.qca.txt"), tmp_path / "Calib.qca.txt")
    cameras = ["cam01", "cam02", "cam03", "cam04"]
    session = load_session(_session(tmp_path, "Calib.qca.txt", cameras))
    assert session.camera_names == ("cam01", "cam02", "cam03", "cam04")
    assert session.cameras[0].image_size == (1088, 1920)


def test_session_names_a_toml_and_refuses_a_pickle(tmp_path: Path) -> None:
    (tmp_path / "Calib.toml").write_text(
        "".join(
            f'[{c}]\nname = "{c}"\nsize = [1280.0, 720.0]\n'
            "matrix = [[1000.0, 0.0, 640.0], [0.0, 1000.0, 360.0], [0.0, 0.0, 1.0]]\n"
            f"distortions = [0.0, 0.0, 0.0, 0.0]\nrotation = [{r}]\n"
            f"translation = [{t}]\nfisheye = false\n\n"
            # Two upright cameras 3 m from the origin of a Z-up world, looking along +-x.
            for c, r, t in (
                ("cam01", "1.2092, -1.2092, 1.2092", "0.0, 1.0, 3.0"),
                ("cam02", "1.2092, 1.2092, -1.2092", "0.0, 1.0, 3.0"),
            )
        )
    )
    session = load_session(_session(tmp_path, "Calib.toml", ["cam01", "cam02"]))
    assert session.camera_names == ("cam01", "cam02")
    assert all(abs(c.centre_m[1] - 1.0) < 1e-3 for c in session.cameras)  # Z up -> Y up
    (tmp_path / "calib.pickle").write_bytes(b"x")
    _session(tmp_path, "calib.pickle", ["cam01", "cam02"])
    with pytest.raises(SessionError, match="calibrate import --opencap"):
        load_session(tmp_path)
