"""Dataset planning, shards and windows; the benchmark stays out of the training data."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from benchmarks.accuracy import AccuracyConfig
from pipeline.markers import KEYPOINTS, ROOT
from pipeline.synthetic.motion_types import COORDINATES
from pipeline.synthetic.seeds import BENCH_SEED
from training.dataset import DatasetConfig, plan_clips, split_of, synthesize_split
from training.presets import PRESETS
from training.procedural import ProceduralConfig, procedural_motion
from training.sources import read_coordinates, write_coordinates
from training.windows import DatasetError, load_split


def _bench_keys() -> set[tuple[str, int]]:
    """(motion, seed) of every trial benchmarks.accuracy synthesizes (static included)."""
    names = AccuracyConfig().motion_names()
    keys = {(m, BENCH_SEED + i) for i, m in enumerate(names)}
    return keys | {("static", BENCH_SEED + i) for i in range(len(names))}


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_presets_are_disjoint_from_the_benchmark(preset: str) -> None:
    cfg = PRESETS[preset].data
    clips = plan_clips(cfg)
    library = {(c.name, c.seed) for c in clips if c.source == "library"}
    assert library and not library & _bench_keys()
    assert max(c.seed for c in clips) < BENCH_SEED
    assert max(c.subject for c in clips) < BENCH_SEED


def test_seeds_reaching_the_benchmark_are_refused(tiny_config: DatasetConfig) -> None:
    tiny = tiny_config
    with pytest.raises(DatasetError, match="below the benchmark"):
        replace(tiny, library_seed_start=BENCH_SEED - 1, library_clips_per_motion=2).check()
    with pytest.raises(DatasetError, match="below the benchmark"):
        replace(tiny, subject_seed_start=BENCH_SEED).check()


def test_split_is_by_subject_and_80_10_10() -> None:
    splits = [split_of(s) for s in range(20)]
    assert splits.count("train") == 16 and splits.count("val") == 2 and splits.count("test") == 2
    clips = plan_clips(PRESETS["small"].data)
    for c in clips:  # every variant of a clip is on its own base subject, hence in one split
        assert len(set(c.uniforms)) == len(c.uniforms)
    per_subject = {}
    for c in clips:
        per_subject.setdefault(c.subject, 0)
        per_subject[c.subject] += 1
    assert max(per_subject.values()) - min(per_subject.values()) <= 1  # balanced


def test_plan_is_deterministic(tiny_config: DatasetConfig) -> None:
    tiny = tiny_config
    assert plan_clips(tiny) == plan_clips(tiny)
    assert plan_clips(tiny) != plan_clips(replace(tiny, seed=1))


def test_shards_and_windows(tiny_data: Path) -> None:
    ws = load_split(tiny_data, "train")
    assert ws.keypoints.shape[1:] == (20, 3) and ws.markers.shape[1:] == (43, 3)
    # root-centred on the clean midHip
    np.testing.assert_allclose(ws.keypoints[:, KEYPOINTS.index(ROOT)], 0.0, atol=1e-6)
    kp, mk, h, m = ws.windows(np.arange(ws.n_windows))
    assert kp.shape == (ws.n_windows, 60, 20, 3) and mk.shape == (ws.n_windows, 60, 43, 3)
    assert (1.3 < h).all() and (h < 2.1).all() and (30 < m).all() and (m < 120).all()
    # one subject (height) per window: no window crosses a clip boundary
    frames = ws.starts[:, None] + np.arange(60)
    assert (ws.height_m[frames] == ws.height_m[ws.starts][:, None]).all()
    # 50% overlap inside a clip
    assert 30 in np.diff(ws.starts)
    # every split is present, and a body never crosses splits
    for split in ("val", "test"):
        assert load_split(tiny_data, split).n_windows > 0


def test_limited_windows_and_missing_dataset(tiny_data: Path, tmp_path: Path) -> None:
    assert load_split(tiny_data, "train", max_windows=5).n_windows == 5
    with pytest.raises(DatasetError, match="dataset.json"):
        load_split(tmp_path, "train")


def test_synthesize_split_matches_the_shards(tiny_data: Path, tiny_config: DatasetConfig) -> None:
    tiny = tiny_config
    ws = synthesize_split(tiny, "test")
    shards = load_split(tiny_data, "test")
    assert ws.n_windows == shards.n_windows
    np.testing.assert_allclose(ws.keypoints, shards.keypoints, atol=1e-6)


def test_mot_files_are_a_source(tmp_path: Path, tiny_config: DatasetConfig) -> None:
    tiny = tiny_config
    coords = procedural_motion(3, ProceduralConfig(duration_s=2.5, rate_hz=120.0))
    mot = write_coordinates(coords, tmp_path / "user.mot")
    back = read_coordinates(mot, 60.0)
    assert back.names == COORDINATES and back.values.shape == (151, len(COORDINATES))
    np.testing.assert_allclose(back.values, coords.values[::2], atol=2e-3)  # times: 1 µs
    cfg = replace(
        tiny, mot_files=(str(mot),), chunk_s=1.0, procedural_clips=0, library_motions=("walk",)
    )
    mots = [c for c in plan_clips(cfg, {str(mot): 2.5}) if c.source == "mot"]
    assert [c.start_s for c in mots] == [0.0, 1.0, 2.0]


def test_placements_move_keypoints_not_markers(tiny_config: DatasetConfig) -> None:
    """A random placement shifts each keypoint by <= 4 cm (x the body's scale); markers stay."""
    from training.dataset import render_clips
    from training.placement import PlacementError

    clip = next(c for c in plan_clips(tiny_config) if c.source == "library" and c.name == "walk")
    ours_kp, ours_mk, ours_meta = render_clips(clip.subject, [clip], tiny_config, {})
    placed = replace(tiny_config, placements=(("random", 1.0),))
    kp, mk, meta = render_clips(clip.subject, [clip], placed, {})
    # shards are centred on the (moved) midHip: markers differ by that one translation only
    root_move = ours_mk - mk
    np.testing.assert_allclose(root_move, np.broadcast_to(root_move[:, :1], mk.shape), atol=1e-5)
    shift = np.linalg.norm(kp - ours_kp + root_move[:, :1], axis=2)  # ground-frame move
    body = [i for i, k in enumerate(KEYPOINTS) if k != ROOT]
    assert 0.005 < shift[:, body].max() < 0.04 * 1.25 and shift[:, body].min() >= 0.0
    assert ours_meta[0]["placement"] == "none" and meta[0]["placement"] == "random"
    again, _, _ = render_clips(clip.subject, [clip], placed, {})
    np.testing.assert_array_equal(again, kp)  # the same clip always gets the same placement
    with pytest.raises(PlacementError, match="no placement"):
        replace(tiny_config, placements=(("nope", 1.0),)).check()


def test_external_clips_render_on_more_variants(tiny_config: DatasetConfig) -> None:
    cfg = replace(tiny_config, mot_files=("real.mot",), external_renders_per_clip=5)
    clips = plan_clips(cfg, {"real.mot": 25.0})
    real = [c for c in clips if c.source == "mot"]
    assert len(real) == 3 and all(len(c.uniforms) == 5 for c in real)
    assert all(len(c.uniforms) == 1 for c in clips if c.source != "mot")
    with pytest.raises(DatasetError, match="external_renders_per_clip"):
        replace(cfg, external_renders_per_clip=6).check()
