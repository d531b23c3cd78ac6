import numpy as np

from benchmarks.consistency import DOFS, disjoint_splits, rmse_deg, subsets


def test_every_subset_of_two_or_more_and_the_disjoint_pairs() -> None:
    cams = ("cam01", "cam02", "cam03", "cam04")
    subs = subsets(cams)
    assert len(subs) == 6 + 4 + 1 and subs[-1] == cams
    assert subsets(cams, (2,))[:6] == subsets(cams)[:6] and subsets(cams, (2,))[-1] == cams
    splits = {(a, b) for a, b in disjoint_splits(cams)}
    assert splits == {
        (("cam01", "cam02"), ("cam03", "cam04")),
        (("cam01", "cam03"), ("cam02", "cam04")),
        (("cam01", "cam04"), ("cam02", "cam03")),
    }
    assert disjoint_splits(cams[:3]) == []


def test_rmse_is_over_the_frames_both_runs_have() -> None:
    a = (np.arange(0, 10), np.zeros((10, len(DOFS))))
    b = (np.arange(5, 15), np.full((10, len(DOFS)), 2.0))
    b[1][:, 0] = 0.0
    r = rmse_deg(a, b)
    assert r["frames"] == 5 and r["per_dof"]["pelvis_tilt"] == 0.0
    assert r["per_dof"]["knee_angle_r"] == 2.0
    assert r["mean"] == (2.0 * (len(DOFS) - 1)) / len(DOFS)
    assert rmse_deg(a, (np.arange(20, 25), b[1][:5]))["mean"] is None


def test_the_dofs_are_coordinates_of_the_model_ik_writes() -> None:
    from pipeline.opensim.model import load_model
    from pipeline.opensim.setup import markerset_files

    model = load_model(markerset_files("lstm").model)
    names = {c.getName() for c in model.getCoordinateSet()}
    assert len(set(DOFS)) == 12 and set(DOFS) <= names


def test_subsets_read_the_whole_rigs_pose_outputs_instead_of_the_videos(tmp_path) -> None:
    """A camera's 2D keypoints do not depend on the other cameras: the pose model runs once."""
    import json

    from benchmarks.consistency import _on_rig_pose
    from pipeline.camera import Camera, save_cameras
    from pipeline.session import load_session

    root = tmp_path / "session"
    root.mkdir()
    K = np.array([[1000.0, 0, 640], [0, 1000.0, 360], [0, 0, 1]])
    cams = [Camera(n, K, np.zeros(5), (1280, 720), np.eye(3), np.zeros(3)) for n in ("a", "b")]
    save_cameras(root / "calibration.json", cams)
    for cam in ("a", "b"):
        (root / f"{cam}.mp4").write_bytes(b"x")
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": "auto", "mass_kg": 70.0},
        "calibration": "calibration.json",
        "sync": "none",
        "trials": [{"name": "t", "kind": "dynamic", "videos": {"a": "a.mp4", "b": "b.mp4"}}],
    }
    (root / "session.json").write_text(json.dumps(doc))
    rig_out = tmp_path / "out"
    (rig_out / "t" / "pose").mkdir(parents=True)
    for cam in ("a", "b"):
        (rig_out / "t" / "pose" / f"{cam}.npz").write_bytes(b"x")
    original = load_session(root)
    again = _on_rig_pose(root, original, rig_out, tmp_path / "rig-pose")
    trial = again.trial("t")
    assert trial.source_kind == "keypoints"
    assert trial.sources == {c: (rig_out / "t" / "pose" / f"{c}.npz").resolve() for c in "ab"}
    assert again.sync == "none" and again.subject.height_m is None
    assert [c.name for c in again.cameras] == ["a", "b"]
    assert _on_rig_pose(tmp_path / "rig-pose", again, rig_out, tmp_path / "x") is again
