"""`bench real`'s assembly, on a small synthetic session (the real sample runs in CI through
tests/e2e/test_real_demo.py; the benchmark itself takes minutes)."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from benchmarks.real import V03, run, summary
from pipeline.camera import cameras_to_dict
from pipeline.config import PoseChoice
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import fixed_pair, write_keypoint_upload


def _walk_session(out: Path) -> Path:
    """One 2 s walk seen by two cameras and no static trial, as the real sample has none."""
    cams = fixed_pair()
    trial = synthesize_trial("walk", 3, rate_hz=60.0, duration_s=2.0)
    kp = {}
    for cam in cams:
        path = out / f"{cam.name}.npz"
        path.parent.mkdir(parents=True, exist_ok=True)
        write_keypoint_upload(trial.keypoints_clean, cam, path, "synthetic")
        kp[cam.name] = path.name
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": trial.subject.height_m, "mass_kg": trial.subject.mass_kg},
        "calibration": cameras_to_dict(cams),
        "trials": [{"name": "walk", "kind": "dynamic", "keypoints": kp}],
    }
    (out / "session.json").write_text(json.dumps(doc))
    return out


@pytest.mark.slow
def test_every_enhancer_reports_pairs_pose_and_its_distance_to_v03(tmp_path) -> None:
    session = _walk_session(tmp_path / "session")
    result = run(session, tmp_path / "runs", [V03, "markerflow-lstm"], pose=PoseChoice("auto"))
    assert result["default_enhancer"] == V03 and result["pose_model"] == "auto"
    assert set(result["enhancers"]) == {V03, "markerflow-lstm"}
    assert set(result["pose"]) == set(result["cameras"])  # the report's steps.pose, per camera
    for cam, stats in result["pose"].items():
        assert stats["frames"] > 0 and stats["fps"] > 0, cam
        assert 0.9 <= stats["detected_fraction"] <= 1.0
    assert result["reprojection_px"]["mean"] is not None
    assert result["pairs"] and all("rmse_vs_all_deg" in v for v in result["pairs"].values())
    ours, v03 = result["enhancers"]["markerflow-lstm"], result["enhancers"][V03]
    # v0.3 against itself is 0; another enhancer's kinematics differ from it, but not wildly.
    assert v03["real"]["vs_v03_deg"] == 0.0
    assert 0.0 < ours["real"]["vs_v03_deg"] < 15.0
    # No Pose2Sim venv given: the field is there, empty, and the result says how to fill it.
    assert ours["real"]["vs_pose2sim_deg"] is None and "skipped" in result["pose2sim"]
    assert {"triangulation", "enhancement", "scaling", "ik"} <= set(result["seconds"])
    assert "| pairs, mean |" in summary(result) and "pose model: auto" in summary(result)


def test_bench_real_pose_is_the_run_configs_pose_model(tmp_path: Path) -> None:
    from services.cli.main import app

    args = ["bench", "real", "--workdir", str(tmp_path)]
    result = CliRunner().invoke(app, [*args, "--pose", "nope"])
    assert result.exit_code != 0 and "no pose model 'nope'" in result.output
    result = CliRunner().invoke(app, [*args, "--pose", "stub"])
    assert result.exit_code != 0 and "not the stub" in result.output
    assert not (tmp_path / "runs").exists()  # refused before anything ran
