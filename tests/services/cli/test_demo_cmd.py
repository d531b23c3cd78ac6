import socket
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.io.mot import read_mot
from pipeline.report import read_report
from services.cli.demo_sample import run_sample, sample_summary, trust_lines
from services.cli.main import app
from services.cli.service_demo import demo_server
from services.client import Client
from services.processes import free_port
from tests.pipeline.sample_data import demo_file
from tests.report_docs import make_report, pose_result, triangulation


def test_demo_from_keypoints(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(app, ["demo", "--from-keypoints", "-o", str(out), "--seed", "3"])
    assert result.exit_code == 0, result.output
    assert "rotations, mean of 18 DOFs" in result.output
    mot = read_mot(out / "walk" / "kinematics.mot")
    truth = read_mot(out / "truth" / "walk" / "truth.mot")
    assert mot.values.shape[0] == truth.values.shape[0]
    assert (out / "opensim" / "scaled_lstm.osim").is_file()


def test_demo_from_video(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(app, ["demo", "-o", str(out), "--seed", "5"])
    assert result.exit_code == 0, result.output
    assert "sync walk:cam1" in result.output and "exact" in result.output
    assert (out / "session" / "videos" / "walk" / "cam0.mp4").is_file()
    assert (out / "session" / "output" / "walk" / "kinematics.mot").is_file()


# -- `demo --service`: the real sample's part ------------------------------------------------

TRUST = {
    "flagged": True,
    "flags": [{"reason": "camera", "camera": "cam03", "message": "cam03 stands out: leave it"}],
    "poorly_observed": ["hip_flexion_r"],
    "dofs": {
        "hip_flexion_r": {"sigma_deg": 10.14, "bound95_deg": 20.0, "poorly_observed": True},
        "knee_angle_r": {"sigma_deg": 6.06, "bound95_deg": 12.0, "poorly_observed": False},
        "arm_flex_r": {"sigma_deg": 2.0, "bound95_deg": 4.0, "poorly_observed": False},
    },
    "calibration": "test",
}
RUN = {"settings": {"selection": {"cameras": ["cam01", "cam02"]}, "pose": {"model": "auto"}}}
BLAZEPOSE = "blazepose-full@0.10.14 (RSmallToe derived)"
REPORT = make_report(
    {
        **dict(pose_result(c, source=BLAZEPOSE) for c in ("cam01", "cam02")),
        "triangulation": triangulation(frames=100, fps=60.0, reprojection_px={"mean": 11.954}),
        "ik": {"frames": 100, "marker_rms_mm": {"mean": 21.24, "max": 25.4}},
        "enhancement": {
            "model": "opencap-v0.3",
            "version": "0.3",
            "subject_height": {"height_m": 1.658, "source": "estimated"},
        },
    }
)


def test_sample_summary_prints_result_and_trust() -> None:
    text = "\n".join(sample_summary({**RUN, "trust": TRUST}, REPORT))
    assert "100 at 60 fps (pose blazepose-full@0.10.14, sync none)" in text
    assert "2: cam01, cam02" in text
    assert "11.95 px" in text and "21.2 mm RMS mean, 25.4 worst" in text
    assert "1.66 m (estimated" in text
    assert "FLAGGED; 3 DOFs, 1 poorly observed (hip_flexion_r)" in text
    assert "  flag         cam03 stands out: leave it" in text
    # the shown DOFs, in SHOWN_DOFS order; a DOF not among them is left out
    assert "±1σ deg      hip_flexion_r 10.1, knee_angle_r 6.1\n" in text + "\n"
    assert "arm_flex_r" not in text


def test_sample_summary_of_a_run_without_pose_steps_or_ik() -> None:
    """A report of the worker's older layout opens through the schema; with no pose step
    the pose model is the run's setting, with no IK no IK line."""
    old = {
        "trial": "walk",
        "kind": "dynamic",
        "status": "done",
        "run_id": 3,
        "trial_id": 2,
        "steps": {"triangulation": dict(REPORT.step("triangulation"))},
        "versions": {"markerflow": "0.1", "models": {"enhancer": {"name": "opencap-v0.3"}}},
    }
    text = "\n".join(sample_summary(RUN, read_report(old)))
    assert "100 at 60 fps (pose auto, sync none)" in text and "IK markers" not in text


def test_trust_lines_without_flags_or_uncertainty() -> None:
    calm = {**TRUST, "flagged": False, "flags": [], "poorly_observed": []}
    assert trust_lines(calm)[0] == "  trust        not flagged; 3 DOFs, none poorly observed"
    assert len(trust_lines(calm)) == 2
    assert "did not run" in trust_lines(None)[0]


def test_service_demo_refuses_a_port_in_use(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        result = CliRunner().invoke(app, ["demo", "--service", "--port", str(port)])
    assert result.exit_code == 1, result.output
    assert f"port {port} is in use" in result.output and "--port N" in result.output
    assert not (tmp_path / ".markerflow-demo").exists()


@pytest.mark.slow
@pytest.mark.integration
def test_service_demo_processes_the_real_sample(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The real sample through `markerflow serve` as the demo runs it: the real pose model
    (the server's default is the stub), no sync, a null height, and the run's trust printed."""
    demo_file("Calib.qca.txt")  # skips when the sample is not installed
    data_dir = tmp_path / "demo"
    with demo_server(data_dir, free_port()) as server, Client(server.base_url, server.token) as api:
        result = run_sample(api, data_dir)
        (run,) = result.runs
        subject_id = api.request("GET", f"/sessions/{result.session_id}").json()["subject_id"]
        subject = api.request("GET", f"/subjects/{subject_id}").json()
    out = capsys.readouterr().out
    assert run["status"] == "done"
    assert run["settings"]["pose"]["model"] == "auto"
    assert run["settings"]["sync"]["method"] == "none"
    assert run["settings"]["selection"]["cameras"] == ["cam01", "cam02", "cam03", "cam04"]
    assert subject["height_m"] is None and subject["mass_kg"] == 70.0
    trust = run["trust"]
    assert trust is not None and trust["dofs"]
    assert "frames       100 at 60 fps (pose blazepose" in out and "sync none" in out
    assert "cameras      4: cam01, cam02, cam03, cam04" in out
    reproj = float(out.split("reprojection ")[1].split(" px")[0])
    ik_mm = float(out.split("IK markers   ")[1].split(" mm")[0])
    assert 0.5 < reproj < 30.0 and 5.0 < ik_mm < 40.0, out
    assert ("FLAGGED" if trust["flagged"] else "not flagged") in out
    for flag in trust["flags"]:
        assert flag["message"] in out
    sigma = trust["dofs"]["knee_angle_r"]["sigma_deg"]
    assert f"knee_angle_r {sigma:.1f}" in out
