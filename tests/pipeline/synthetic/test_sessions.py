import copy
import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from pipeline.camera import cameras_to_dict, load_cameras
from pipeline.errors import SessionFormatError
from pipeline.io.mot import read_mot
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.sessions import (
    SessionConfig,
    truth_kinematics,
    validate_session,
    write_session,
)
from pipeline.synthetic.subjects import make_subject
from pipeline.video import probe_video
from services.cli.synth_session_cmd import parse_resolution, synth_session

SIZE = (320, 180)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory):
    root = tmp_path_factory.mktemp("session")
    calls = []
    cfg = SessionConfig(motions=("static", "walk"), seed=4, resolution=SIZE, duration_s=0.4)
    result = write_session(root, cfg, on_video=lambda t, c: calls.append((t, c)))
    return root, result, calls


def test_writes_every_file(session) -> None:
    root, result, calls = session
    assert calls == [("static", "cam0"), ("static", "cam1"), ("walk", "cam0"), ("walk", "cam1")]
    for rel in ["session.json", "calibration.json"]:
        assert (root / rel).is_file()
    for trial in ("static", "walk"):
        for name in ("keypoints.trc", "markers.trc", "truth.mot", "subject.json", "offsets.json"):
            assert (root / "truth" / trial / name).is_file()
        for cam in ("cam0", "cam1"):
            assert (root / "videos" / trial / f"{cam}.mp4").is_file()
    assert not list(root.rglob(".*.tmp*"))


def test_session_json_follows_the_schema(session) -> None:
    root, result, _ = session
    doc = json.loads((root / "session.json").read_text())
    validate_session(doc, "session.json", root)
    assert doc == result.document
    assert doc["format"] == "markerflow-session" and doc["version"] == 1
    subject = make_subject(4)
    assert doc["subject"] == {"height_m": subject.height_m, "mass_kg": subject.mass_kg, "sex": None}
    assert doc["calibration"] == "calibration.json"
    assert [(t["name"], t["kind"]) for t in doc["trials"]] == [
        ("static", "static"),
        ("walk", "dynamic"),
    ]
    assert doc["trials"][1]["videos"] == {
        "cam0": "videos/walk/cam0.mp4",
        "cam1": "videos/walk/cam1.mp4",
    }


def test_calibration_is_the_seeds_rig(session) -> None:
    root, result, _ = session
    loaded = load_cameras(root / "calibration.json")
    assert cameras_to_dict(loaded) == cameras_to_dict(virtual_rig(4, resolution=SIZE).cameras)


def test_truth_kinematics_start_at_camera_0s_first_frame(session) -> None:
    root, _, _ = session
    truth_dir = root / "truth" / "walk"
    raw = read_mot(truth_dir / "truth.mot")
    shifted = truth_kinematics(truth_dir, 6)
    assert shifted.names == raw.names
    np.testing.assert_array_equal(shifted.values, raw.values)
    # Output frame 0 is camera 0's frame 6, which shows truth frame 6 (60 fps): 0.1 s earlier.
    np.testing.assert_allclose(shifted.times, raw.times - 0.1)
    assert truth_kinematics(truth_dir, 0).times[0] == raw.times[0]


def test_truth_offsets_and_one_subject(session) -> None:
    root, result, _ = session
    heights = set()
    for trial in ("static", "walk"):
        truth = root / "truth" / trial
        offsets = json.loads((truth / "offsets.json").read_text())
        assert offsets["offsets_frames"]["cam0"] == 0 and offsets["offsets_frames"]["cam1"] != 0
        assert tuple(offsets["offsets_frames"].values()) == result.offsets_frames[trial]
        assert offsets["fps"] == 60.0 and "i - offset" in offsets["convention"]
        for cam, n in offsets["n_frames"].items():
            assert n == offsets["truth_frames"] + offsets["offsets_frames"][cam]
            info = probe_video(root / "videos" / trial / f"{cam}.mp4")
            assert info.frame_count == n and (info.width, info.height) == SIZE
            assert info.fps == pytest.approx(60.0)
        heights.add(json.loads((truth / "subject.json").read_text())["height_m"])
    assert len(heights) == 1


def _bad(doc: dict, path: tuple, value) -> dict:
    out = copy.deepcopy(doc)
    node = out
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        (("format",), "other", "not a markerflow session"),
        (("version",), 2, "version"),
        (("subject", "height_m"), -1.0, "height_m"),
        (("subject", "mass_kg"), "70", "mass_kg"),
        (("subject", "sex"), "x", "sex"),
        (("calibration",), {"cams": []}, "cameras"),
        (("calibration",), 3, "calibration"),
        (("trials",), [], "trials"),
        (("trials", 0, "kind"), "warmup", "kind"),
        (("trials", 1, "name"), "static", "twice"),
        (("trials", 0, "videos"), KeyError, "exactly one"),
        (("trials", 0, "videos"), {}, "non-empty"),
        (("trials", 0, "videos", "cam0"), 5, "path"),
    ],
)
def test_validation_rejects(session, path, value, match: str) -> None:
    doc = session[1].document
    with pytest.raises(SessionFormatError, match=match):
        validate_session(_bad(doc, path, value))


def test_validation_accepts_keypoint_trials_and_inline_calibration(session, tmp_path) -> None:
    doc = copy.deepcopy(session[1].document)
    doc["calibration"] = cameras_to_dict(virtual_rig(0).cameras)
    doc["trials"][1] = {"name": "walk", "kind": "dynamic", "keypoints": {"cam0": "a.npz"}}
    validate_session(doc)
    with pytest.raises(SessionFormatError, match="missing file"):
        validate_session(doc, session_dir=tmp_path)


@pytest.mark.parametrize("motions", [(), ("static", "static"), ("moonwalk",)])
def test_bad_session_configs(motions) -> None:
    with pytest.raises(SessionFormatError):
        SessionConfig(motions=motions)


def _app() -> typer.Typer:
    app = typer.Typer()
    app.command()(synth_session)
    return app


def test_cli_writes_a_session(tmp_path: Path) -> None:
    out = tmp_path / "s"
    args = [str(out), "--seed", "3", "--motions", "static, squat", "--resolution", "320x180",
            "--duration-s", "0.2"]  # fmt: skip
    result = CliRunner().invoke(_app(), args)
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "session.json").read_text())
    validate_session(doc, session_dir=out)
    assert [t["name"] for t in doc["trials"]] == ["static", "squat"]
    assert "squat: offsets (frames) cam0 +0, cam1" in result.output
    assert np.isclose(doc["subject"]["height_m"], make_subject(3).height_m)


@pytest.mark.parametrize(
    ("args", "code"),
    [
        (["--resolution", "320by180"], 2),
        (["--resolution", "321x180"], 2),
        (["--motions", "fly"], 1),
    ],
)
def test_cli_errors(tmp_path: Path, args: list[str], code: int) -> None:
    result = CliRunner().invoke(_app(), [str(tmp_path / "s"), "--seed", "0", *args])
    assert result.exit_code == code, result.output
    assert not (tmp_path / "s" / "session.json").exists()


def test_parse_resolution() -> None:
    assert parse_resolution("1920x1080") == (1920, 1080)
    with pytest.raises(typer.BadParameter):
        parse_resolution("1920")
