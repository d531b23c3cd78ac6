"""bench speed's inputs: the demo/synthetic sessions, and what Pose2Sim is given."""

from __future__ import annotations

import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

import benchmarks.pose2sim_run as p2s
from benchmarks.consistency import DOFS
from benchmarks.pose2sim_run import _A, _calib_toml, _edit_config, prepare_project
from benchmarks.speed import synthetic_session
from pipeline.io.mot import read_mot
from pipeline.pose.keypoint_files import read_keypoints_npz, read_openpose_json
from pipeline.session import SubjectInfo, load_session

CONFIG = """[project]
multi_person = false
participant_height = 'auto' # 'auto', float
participant_mass = 70.0 # kg
frame_rate = 'auto' # fps
frame_range = 'auto' # 'auto', 'all'
[pose]
pose_model = 'Body_with_feet'  #With RTMLib:
[filtering]
display_figures = true # true or false
save_filt_plots = true
show_interp_indices = true
"""


def test_pose2sim_gets_our_cameras_in_its_z_up_world(tmp_path: Path) -> None:
    session = load_session(synthetic_session(tmp_path / "s"))
    calib = tomllib.loads(_calib_toml(session))
    point = np.array([[0.3, 1.1, -0.2]])  # ours: Y up
    for cam in session.cameras:
        c = calib[cam.name]
        R, _ = cv2.Rodrigues(np.array(c["rotation"]))
        zup = point @ _A.T  # the same point in Pose2Sim's world
        px, _ = cv2.projectPoints(
            zup,
            cv2.Rodrigues(R)[0],
            np.array(c["translation"]),
            np.array(c["matrix"]),
            np.array(c["distortions"]),
        )
        np.testing.assert_allclose(px.reshape(-1, 2), cam.project(point), atol=1e-6)
        assert c["size"] == [float(v) for v in cam.image_size]


def test_pose2sim_reads_the_same_keypoints_as_openpose_json(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    session = load_session(synthetic_session(tmp_path / "s"))
    root = tmp_path / "p2s"
    # No Pose2Sim venv here: its demo Config.toml is stood in for by the lines it edits.
    monkeypatch.setattr(p2s, "_config_text", lambda _py, s, fps: _edit_config(CONFIG, s, fps))
    prepare_project(session, root, Path("/no/pose2sim/python"))
    walk = next(t for t in session.trials if t.kind == "dynamic")
    for cam in session.cameras:
        ours = read_keypoints_npz(walk.sources[cam.name]).to_markerflow()
        theirs = read_openpose_json(root / "pose" / f"{cam.name}_json").to_markerflow()
        assert theirs.shape == ours.shape
        seen = ours[..., 2] > 0
        np.testing.assert_allclose(theirs[seen][:, :2], ours[seen][:, :2], atol=1e-6)
    config = tomllib.loads((root / "Config.toml").read_text())
    assert config["project"]["participant_height"] == round(session.subject.height_m, 3)
    assert config["project"]["participant_mass"] == round(session.subject.mass_kg, 3)
    assert config["project"]["frame_rate"] == 60
    assert config["project"]["frame_range"] == "all"
    assert config["pose"]["pose_model"] == "BODY_25"
    assert config["filtering"]["display_figures"] is False


def test_pose2sim_kinematics_are_read_on_its_frames(tmp_path: Path) -> None:
    # The first rows of what Pose2Sim 0.10.49 wrote on the real sample's BlazePose keypoints.
    written = Path(__file__).parent / "data" / "pose2sim_0-99_filt_butterworth_LSTM.mot"
    (tmp_path / "kinematics").mkdir()
    (tmp_path / "kinematics" / written.name).write_bytes(written.read_bytes())
    frames, values = p2s.kinematics_on_frames(tmp_path, 60.0, DOFS)
    np.testing.assert_array_equal(frames, [0, 1, 2, 3])
    assert values.shape == (4, len(DOFS))
    mot = read_mot(written)
    np.testing.assert_allclose(values[:, DOFS.index("knee_angle_r")], mot.column("knee_angle_r"))
    (tmp_path / "kinematics" / "other_LSTM.mot").write_bytes(written.read_bytes())
    with pytest.raises(RuntimeError, match="expected one"):
        p2s.kinematics_on_frames(tmp_path, 60.0, DOFS)


def test_an_unknown_height_stays_auto_for_pose2sim() -> None:
    text = _edit_config(CONFIG, SubjectInfo(height_m=None, mass_kg=63.5, sex=None), 60.0)
    project = tomllib.loads(text)["project"]
    assert project["participant_height"] == "auto"
    assert project["participant_mass"] == 63.5


@pytest.mark.slow
def test_bench_speed_runs_ik_side_by_side_on_a_synthetic_session(tmp_path: Path) -> None:
    from benchmarks.speed import SpeedBenchConfig, run, summary
    from pipeline.stage_configs import UncertaintyConfig

    result = run(SpeedBenchConfig(repeats=1, ik_pairs=2, workdir=tmp_path))
    assert result["input"]["kind"] == "synthetic"
    pairs = result["ik_speedup_per_pair"]
    assert len(pairs) == 2 and all(p > 0 for p in pairs)
    assert result["ik_speedup_2_vs_1_cores"] == pytest.approx(sum(pairs) / 2)  # median of 2
    s = result["seconds"]
    assert s["ik_1_core"] > 0 and s["ik_n_cores"] > 0
    throughput = result["parallel_ik_throughput_per_repeat"]
    assert len(throughput) == 1 and 0.3 < throughput[0] < 2.6  # 2 workers: at most ~2
    detail = result["details"][0]
    assert detail["chunks"] == 2 and detail["ik_max_diff_deg"] < 0.05
    assert result["post_pose_over_ik"] > 1.0
    # The uncertainty step's re-solves solve the budget's share of the trial's IK frames.
    solved, own = detail["uncertainty_ik_frames"]
    budget = UncertaintyConfig().ik_budget * own
    assert budget - 10 <= solved <= budget, (solved, own)
    assert s["uncertainty"] > 0 and result["uncertainty_over_ik"] > 0
    assert "side-by-side pairs" in summary(result) and "uncertainty step" in summary(result)


def test_add_bystander_puts_a_second_person_beside_the_subject(tmp_path: Path) -> None:
    from dataclasses import replace

    from benchmarks.demo_inputs import add_bystander
    from pipeline.camera import save_cameras
    from pipeline.synthetic.rig import virtual_rig
    from pipeline.synthetic.trials import synthesize_trial
    from pipeline.synthetic.views import write_keypoint_upload

    cams = [replace(c, name=f"cam{i + 1:02d}") for i, c in enumerate(virtual_rig(5, 4).cameras)]
    save_cameras(tmp_path / "calib.json", cams)
    trial = synthesize_trial("walk", 5, rate_hz=60.0, duration_s=1.0)
    for cam in cams:
        write_keypoint_upload(trial.keypoints_clean, cam, tmp_path / f"{cam.name}.npz", "s")
    out = add_bystander(tmp_path, tmp_path / "calib.json", tmp_path / "two")
    for c, cam in enumerate(cams):
        own = np.load(tmp_path / f"{cam.name}.npz")["keypoints"]
        both = np.load(out / f"{cam.name}.npz")["keypoints"]
        T = len(own)
        assert both.shape == (T, 2, *own.shape[1:])
        two = (both[:, :, :, 2] > 0).any(axis=2).all(axis=1)  # frames with two people seen
        if c == 0:
            assert not two.any()
            np.testing.assert_array_equal(both[:, 0], own)
            continue
        assert two.sum() == T - 2 * (T // 5) and two[T // 2] and not two[0]
        mid = T // 2
        subject, ghost = (both[mid, 1], both[mid, 0]) if c == 1 else (both[mid, 0], both[mid, 1])
        np.testing.assert_array_equal(subject, own[mid])
        seen = ghost[:, 2] > 0
        assert seen.sum() > 0.5 * len(seen)
        assert np.all((ghost[seen, 0] >= 0) & (ghost[seen, 0] < cam.image_size[0]))
        origin = np.load(tmp_path / f"{cams[0 if c == 2 else c].name}.npz")["keypoints"][mid]
        np.testing.assert_allclose(ghost[seen, 1], origin[seen, 1])  # only moved sideways
        shift = ghost[seen, 0] - origin[seen, 0]
        assert np.ptp(shift) < 1e-6 and abs(shift[0]) > 0.5 * np.ptp(origin[seen, 1])
