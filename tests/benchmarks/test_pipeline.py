"""The pipeline benchmark end to end: render videos, stub detector, sync, DLT, IK."""

from pathlib import Path

from benchmarks.pipeline import PipelineBenchConfig, run, summary


def test_video_session_end_to_end(tmp_path: Path) -> None:
    config = PipelineBenchConfig(motions=("static", "squat"), duration_s=2.0, seed=11)
    result = run(config, workdir=tmp_path)
    for v in result["sync"].values():
        assert v["found_offset_frames"] == v["true_offset_frames"]
    assert any(v["true_offset_frames"] != 0 for v in result["sync"].values())
    assert result["keypoints_3d_rmse_mm"] < 10.0
    assert result["kinematics"]["rot_mean_deg"] < 8.0
    assert set(result["steps"]) == {
        "pose",
        "triangulation",
        "enhancement",
        "scaling",
        "ik",
        "uncertainty",
    }
    assert all(v["seconds"] > 0 and v["fps"] > 0 for v in result["steps"].values())
    assert "sync squat:cam1" in summary(result)
    assert (tmp_path / "session" / "output" / "squat" / "kinematics.mot").is_file()
    assert (tmp_path / "session" / "output" / "squat" / "report.json").is_file()
