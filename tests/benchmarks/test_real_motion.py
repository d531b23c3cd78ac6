"""bench enhancers' real-motion condition, on a C3D written from a known motion (no test may
read ../shared/mocap: a fresh clone has none)."""

from pathlib import Path

import numpy as np
import pytest

from benchmarks.enhancers import EnhancersBenchConfig, load_enhancers
from benchmarks.real_motion import RealMotionConfig, run, table, trained_on, window
from pipeline.markers import ROTATIONAL_DOFS
from pipeline.opensim.mocap import markerset_path
from pipeline.opensim.model import add_markers, load_model, marker_positions, scale_uniformly
from pipeline.opensim.setup import markerset_files
from pipeline.trajectories import Coordinates
from tests.pipeline.opensim.test_mocap import RATE, _cmu_names, _truth, _write_c3d

pytest.importorskip("ezc3d")


def test_a_window_starts_at_zero_and_moves_back_for_a_short_recording() -> None:
    t = np.arange(0, 301) / 60.0  # 5 s
    coords = Coordinates(("a",), t[:, None], t)
    w = window(coords, skip_s=1.0, window_s=3.0)
    assert w.times[0] == 0.0 and w.times[-1] == pytest.approx(3.0)
    assert w.values[0, 0] == pytest.approx(1.0)
    late = window(coords, skip_s=1.0, window_s=4.5)  # 1 s + 4.5 s > 5 s: starts at 0.5 s
    assert late.values[0, 0] == pytest.approx(0.5) and late.times[-1] == pytest.approx(4.5)


def test_the_cards_say_what_was_trained_on() -> None:
    assert "01_01.c3d" in (trained_on("markerflow-lstm") or [])
    assert trained_on("opencap-v0.3") is None  # not our card: unknown, not "held out"


@pytest.mark.slow
def test_recorded_motion_is_scored_per_enhancer_and_held_out_where_the_card_says(
    tmp_path: Path,
) -> None:
    model = load_model(markerset_files("lstm").model)
    add_markers(model, markerset_path("cmu"))
    scale_uniformly(model, 1.05)
    c3d = _write_c3d(tmp_path / "squat.c3d", marker_positions(model, _truth(), _cmu_names(), RATE))
    names = ("markerflow-lstm",)  # v0.3's "not ours: null" is test_the_cards_say_what_...'s
    enhancers = load_enhancers(EnhancersBenchConfig(enhancers=names))
    config = RealMotionConfig(c3d_files=(str(c3d),), window_s=1.0, skip_s=0.5)
    rows = run(config, enhancers, set(names), tmp_path / "work")
    for name in names:
        row = rows[name]["files"]["squat"]
        assert "error" not in row, row
        assert row["seconds_of_motion"] == pytest.approx(1.0, abs=0.02)
        # A squat with 18 mm keypoint noise: a few degrees, as on the synthetic benchmark.
        assert 0.5 < row["rot_mean_deg"] < 10.0 and row["rot_max_deg"] >= row["rot_mean_deg"]
        assert rows[name]["all"]["rot_mean_deg"] == pytest.approx(row["rot_mean_deg"])
    ours = rows["markerflow-lstm"]
    assert ours["files"]["squat"]["in_training"] is False  # not among its card's C3D files
    assert ours["held_out"]["rot_mean_deg"] == pytest.approx(ours["all"]["rot_mean_deg"])
    assert (tmp_path / "work" / "mocap" / "squat.mot").is_file()  # converted once, kept
    lines = table(rows, [str(c3d)])
    assert any(line.startswith("| squat |") and "*" not in line for line in lines)
    assert rows["markerflow-lstm"]["files"]["squat"]["worst_dof"] in ROTATIONAL_DOFS
