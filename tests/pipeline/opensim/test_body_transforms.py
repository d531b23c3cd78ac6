"""Body transforms against OpenSim's own BodyKinematics analysis (AnalyzeTool: its own model,
its own states from the .mot), on the scaled model of conftest.py, through the written JSON."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import opensim as osim
import pytest
from scipy.spatial.transform import Rotation

from pipeline.errors import InverseKinematicsError
from pipeline.io.mot import read_mot, write_mot
from pipeline.opensim.body_transforms import (
    BODIES_FILE,
    body_transforms,
    continuous_sign,
    write_body_transforms,
)
from pipeline.opensim.setup import opensim_log
from pipeline.trajectories import Coordinates
from tests.pipeline.opensim.uniform_subject import GAIT, RATE_HZ, motion

MAX_ORIGIN_M = 1e-4  # 0.1 mm
MAX_ANGLE_DEG = 0.01


def _body_kinematics(model_path: Path, mot: Path, times: np.ndarray, out: Path) -> dict:
    """OpenSim's BodyKinematics of ``mot``: per body ``(T, 3)`` centre of mass in ground and
    ``(T, 3)`` body-fixed X-Y-Z angles (deg)."""
    tool = osim.AnalyzeTool()
    tool.setName("independent")
    tool.setModelFilename(str(model_path))
    tool.setCoordinatesFileName(str(mot))
    tool.setLowpassCutoffFrequency(-1)
    tool.setInitialTime(float(times[0]))
    tool.setFinalTime(float(times[-1]))
    tool.setResultsDir(str(out))
    analysis = osim.BodyKinematics()
    analysis.setInDegrees(True)
    tool.getAnalysisSet().cloneAndAppend(analysis)
    setup = out / "analyze_setup.xml"
    tool.printToXML(str(setup))
    with opensim_log(out / "analyze.log"):
        assert osim.AnalyzeTool(str(setup)).run()
    table = read_mot(out / "independent_BodyKinematics_pos_global.sto")
    return {
        c[: -len("_X")]: (
            np.stack([table.column(c[:-1] + a) for a in "XYZ"], axis=1),
            np.stack([table.column(c[:-1] + a) for a in ("Ox", "Oy", "Oz")], axis=1),
        )
        for c in table.names
        if c.endswith("_X") and c != "center_of_mass_X"  # the whole body's
    }


def _every_coordinate(model_path: Path, partial: Coordinates) -> Coordinates:
    """``partial`` with every other coordinate of the model at its default, as kinematics.mot
    has them (AnalyzeTool would set the missing ones to 0, not to their defaults)."""
    model = osim.Model(str(model_path))  # kept alive while its coordinates are read
    names, columns = [], []
    for c in model.getCoordinateSet():
        names.append(c.getName())
        if c.getName() in partial.names:
            columns.append(partial.column(c.getName()))
        else:
            rotational = c.getMotionType() == 1
            value = np.degrees(c.getDefaultValue()) if rotational else c.getDefaultValue()
            columns.append(np.full(partial.times.shape, value))
    return Coordinates(tuple(names), np.stack(columns, axis=1), partial.times)


@pytest.fixture(scope="module")
def written(scaled: dict, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("bodies")
    model_path = scaled["lstm"].model_path
    mot = write_mot(out / "kinematics.mot", _every_coordinate(model_path, motion(**GAIT)))
    coords = read_mot(mot)
    transforms = body_transforms(model_path, coords, log_path=out / "bodies.log")
    path = write_body_transforms(out / BODIES_FILE, transforms, RATE_HZ)
    return {
        "doc": json.loads(path.read_text()),
        "size": path.stat().st_size,
        "independent": _body_kinematics(model_path, mot, coords.times, out),
        "model_path": model_path,
        "coords": coords,
    }


def test_body_poses_match_opensim_body_kinematics(written: dict[str, Any]) -> None:
    doc, independent = written["doc"], written["independent"]
    model = osim.Model(str(written["model_path"]))
    n_frames = len(written["coords"].times)
    assert doc["schema"] == 1 and doc["rate_hz"] == RATE_HZ and len(doc["times"]) == n_frames
    assert {b["name"] for b in doc["bodies"]} == set(independent) and len(independent) == 22
    frames = [0, 7, 15, n_frames - 1]
    for body in doc["bodies"]:
        com_ground, angles = independent[body["name"]]
        com_local = model.getBodySet().get(body["name"]).getMassCenter().to_numpy()
        p = np.array(body["translation"], dtype=float).reshape(-1, 3)
        q = np.array(body["quaternion"], dtype=float).reshape(-1, 4)
        for t in frames:
            rot = Rotation.from_euler("XYZ", angles[t], degrees=True)
            origin = com_ground[t] - rot.apply(com_local)
            assert np.abs(p[t] - origin).max() < MAX_ORIGIN_M, (body["name"], t)
            angle = np.degrees((Rotation.from_quat(q[t]).inv() * rot).magnitude())
            assert angle < MAX_ANGLE_DEG, (body["name"], t, angle)
    pelvis = next(b for b in doc["bodies"] if b["name"] == "pelvis")
    assert np.ptp(np.array(pelvis["translation"]).reshape(-1, 3)[:, 0]) > 0.2  # it walked


def test_geometry_names_every_mesh_with_the_scaled_factors(written: dict[str, Any]) -> None:
    model = osim.Model(str(written["model_path"]))
    meshes = [osim.Mesh.safeDownCast(c) for c in model.getComponentsList()]
    expected = sorted(m.get_mesh_file() for m in meshes if m is not None)
    geometry = [g for b in written["doc"]["bodies"] for g in b["geometry"]]
    assert sorted(g["mesh"] for g in geometry) == expected and len(expected) == 79
    femur = next(b for b in written["doc"]["bodies"] if b["name"] == "femur_r")["geometry"][0]
    assert femur["mesh"] == "femur_r.vtp" and femur["asset"] == "femur_r.glb"
    assert femur["offset"] == {"translation": [0.0, 0.0, 0.0], "quaternion": [0.0, 0.0, 0.0, 1.0]}
    # scaled on a 1.08x subject: the femur's mesh is scaled with its body
    assert all(1.0 < s < 1.2 for s in femur["scale"]), femur["scale"]


def test_a_frame_without_coordinates_is_null_and_the_size_is_small(
    written: dict[str, Any],
) -> None:
    coords = written["coords"]
    values = coords.values.copy()
    values[3, 0] = np.nan
    gappy = Coordinates(coords.names, values, coords.times)
    doc_path = write_body_transforms(
        written["model_path"].parent / "gappy.json",
        body_transforms(written["model_path"], gappy),
        RATE_HZ,
    )
    body = json.loads(doc_path.read_text())["bodies"][0]
    assert body["translation"][9:12] == [None] * 3 and body["quaternion"][12:16] == [None] * 4
    assert body["translation"][6:9] == written["doc"]["bodies"][0]["translation"][6:9]
    assert None not in body["translation"][12:]
    # 30 frames x 22 bodies: about 1.6 kB a frame
    assert written["size"] < 30 * 2500


def test_unknown_coordinates_are_refused(written: dict[str, Any]) -> None:
    coords = Coordinates(("no_such_dof",), np.zeros((2, 1)), np.arange(2) / RATE_HZ)
    with pytest.raises(InverseKinematicsError, match="no_such_dof"):
        body_transforms(written["model_path"], coords)


def test_quaternion_signs_are_made_continuous() -> None:
    q = np.array([[[0, 0, 0, 1.0]], [[0, 0, 0.01, -1.0]], [[np.nan] * 4], [[0, 0, -0.02, 1.0]]])
    out = continuous_sign(q / np.linalg.norm(q, axis=2, keepdims=True))
    assert out[1, 0, 3] > 0 and out[3, 0, 3] > 0 and np.isnan(out[2]).all()
    assert (np.einsum("tbi,tbi->tb", out[[0, 1]], out[[1, 3]]) > 0).all()
