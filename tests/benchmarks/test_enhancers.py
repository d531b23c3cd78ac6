"""bench enhancers end to end on one short clip and a few test windows."""

import json
from pathlib import Path

import numpy as np

from benchmarks.enhancers import (
    SHIFT_RANGE_M,
    EnhancersBenchConfig,
    markdown_table,
    placed_keypoints,
    placement_offsets,
    run,
    summarize,
    with_derived_small_toes,
    write_json,
)
from pipeline.markers import KEYPOINTS, ROOT
from pipeline.synthetic.trials import synthesize_trial


def test_one_motion_json_shape(tmp_path: Path) -> None:
    cfg = EnhancersBenchConfig(
        quick=True,
        quick_duration_s=1.0,
        enhancers=("opencap-v0.3",),
        motions=("walk",),
        test_windows=8,
        placements=("shifted",),
    )
    result = run(cfg, workdir=tmp_path)
    assert result["reference"] == "opencap-v0.3"
    v03 = result["enhancers"]["opencap-v0.3"]
    assert set(v03["test_rmse_mm"]) == {"body", "arm"}
    assert 5.0 < v03["test_rmse_mm"]["body"] < 100.0
    kin = v03["kinematics"]
    assert set(kin) == {"in_distribution", "overall"}  # walk is in-distribution only
    for k in ("rot_mean_deg", "rot_max_deg", "trans_mean_mm"):
        assert kin["overall"][k] > 0
    assert kin["overall"]["rot_max_deg"] >= kin["overall"]["rot_mean_deg"]
    shifted = v03["placement"]["shifted"]
    assert set(v03["placement"]) == {"shifted"} and shifted["failed"] == 0
    assert shifted["rot_mean_deg"] > 0 and set(v03["placement_motions"]["shifted"]) == {"walk"}
    # the same trial, only the keypoints moved: a different result
    assert shifted["rot_mean_deg"] != kin["overall"]["rot_mean_deg"]
    table = markdown_table(result)
    assert "opencap-v0.3 (reference)" in table and "in-dist" in table
    assert "shifted rot mean / max" in table
    write_json(result, tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["config"]["test_windows"] == 8


def test_failed_motions_are_counted_not_averaged() -> None:
    rows = {
        "walk": {"rot_mean_deg": 2.0, "rot_max_deg": 4.0, "trans_mean_mm": 10.0},
        "supine": {"error": "scaling failed"},
        "prone": {"rot_mean_deg": 4.0, "rot_max_deg": 9.0, "trans_mean_mm": 20.0},
    }
    s = summarize(rows)
    assert s["overall"]["failed"] == 1 and s["overall"]["rot_mean_deg"] == 3.0
    assert s["in_distribution"]["rot_max_deg"] == 4.0
    assert s["out_of_distribution"]["rot_max_deg"] == 9.0


def test_placed_keypoints_move_the_clean_keypoints_and_keep_the_noise_draw() -> None:
    trial = synthesize_trial("walk", 1_000_000, noise_mm=18.0, duration_s=1.0)
    same = placed_keypoints(trial, np.zeros((19, 3)))
    np.testing.assert_allclose(same.positions, trial.keypoints.positions, atol=1e-12)
    offsets = placement_offsets("shifted", trial.subject.seed)
    moved = placed_keypoints(trial, offsets).positions - trial.keypoints.positions
    body = [i for i, k in enumerate(KEYPOINTS) if k != ROOT]
    lengths = np.linalg.norm(moved[:, body], axis=2) / trial.subject.scale
    assert lengths.min() >= SHIFT_RANGE_M[0] - 1e-9 and lengths.max() <= SHIFT_RANGE_M[1] + 1e-9
    # body-frame offsets: fixed length, direction turning with the segment
    assert np.ptp(lengths, axis=0).max() < 1e-9
    assert np.ptp(moved[:, KEYPOINTS.index("RKnee")], axis=0).max() > 1e-3


def test_shifted_placement_is_per_subject_and_reproducible() -> None:
    a, b = placement_offsets("shifted", 7), placement_offsets("shifted", 8)
    np.testing.assert_array_equal(a, placement_offsets("shifted", 7))
    assert np.abs(a - b).max() > 1e-3
    assert placement_offsets("v03_fitted", 7).shape == (19, 3)


def test_blazepose_small_toes_are_derived_from_the_placed_foot() -> None:
    """SMALL_TOE_RULE in 3D: from BlazePose's placement (its foot index 2.9 cm behind our big
    toe) it lands within a few mm of the true small toe, as it should on a real BlazePose run;
    from our own big toe it lands 2-4 cm off, which is what the rule measured from Body25's big
    toe used to do to real foot indices. Nothing else changes."""
    trial = synthesize_trial("walk", 1_000_000, noise_mm=0.0, duration_s=1.0)
    clean = trial.keypoints_clean
    toes = [KEYPOINTS.index(n) for n in ("RSmallToe", "LSmallToe")]
    placed = placed_keypoints(trial, placement_offsets("blazepose", trial.subject.seed))
    moved = with_derived_small_toes(placed).positions
    err_mm = 1e3 * np.linalg.norm(moved[:, toes] - clean.positions[:, toes], axis=2)
    assert err_mm.max() < 5.0
    others = [i for i in range(len(KEYPOINTS)) if i not in toes]
    np.testing.assert_array_equal(moved[:, others], placed.positions[:, others])
    derived = with_derived_small_toes(clean).positions
    off_mm = 1e3 * np.linalg.norm(derived[:, toes] - clean.positions[:, toes], axis=2)
    assert 15.0 < off_mm.mean() < 40.0
