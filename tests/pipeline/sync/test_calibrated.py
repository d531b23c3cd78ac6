"""Calibrated sync: `auto` finds what the full reprojection scan finds, cheaply."""

import numpy as np
import pytest

from pipeline.errors import SyncError
from pipeline.stage_configs import SyncConfig
from pipeline.sync.calibrated import MAX_LAGS_EVALUATED, synchronize_calibrated
from pipeline.synthetic.motions import MOTIONS
from pipeline.synthetic.rig import trial_offsets, virtual_rig
from pipeline.synthetic.trials import synthesize_trial

LEAD_FRAMES = 12  # truth frames before camera 0's first frame


def recorded(motion: str, seed: int, n_cameras: int, offsets, duration_s=3.0, noise_px=1.0):
    """Per camera ``(T, 20, 3)`` keypoints of a synthetic trial, camera ``c`` starting
    ``offsets[c]`` frames before camera 0 (pipeline.sync.velocity's convention)."""
    truth = synthesize_trial(motion, seed, duration_s=duration_s).keypoints_clean.positions
    rig = virtual_rig(seed, n_cameras)
    rng = np.random.default_rng(seed)
    n = len(truth) - 2 * LEAD_FRAMES
    out = []
    for cam, off in zip(rig.cameras, offsets, strict=True):
        seg = truth[LEAD_FRAMES - off : LEAD_FRAMES - off + n]
        uv = cam.project(seg.reshape(-1, 3)).reshape(n, -1, 2)
        uv += rng.normal(0.0, noise_px, uv.shape)
        conf = rng.uniform(0.5, 1.0, uv.shape[:2])
        out.append(np.concatenate([uv, conf[..., None]], axis=2))
    return out, list(rig.cameras)


#: Every motion the synthetic world makes, and two more seeds of the fast ones.
SESSIONS = [(motion, 1) for motion in MOTIONS] + [("squat", 2), ("run", 2)]


@pytest.mark.slow
@pytest.mark.parametrize("motion,seed", SESSIONS)
def test_auto_equals_the_full_scan_within_its_budget(motion: str, seed: int) -> None:
    offsets = trial_offsets(seed, motion, 3)
    kps, cams = recorded(motion, seed, 3, offsets)
    full = synchronize_calibrated(kps, cams, SyncConfig(method="reprojection"))
    auto = synchronize_calibrated(kps, cams, SyncConfig(method="auto"))
    assert auto.offsets_frames == full.offsets_frames
    assert auto.still == full.still and auto.common_span == full.common_span
    assert auto.method == "auto" and full.method == "reprojection"
    if motion != "static":
        assert full.offsets_frames == offsets or any(full.still) or "ambiguous" in auto.status
    assert full.lags_evaluated[1:] == (121, 121)
    assert max(auto.lags_evaluated) <= MAX_LAGS_EVALUATED
    for a, f in zip(auto.status, full.status, strict=True):
        assert a == f or (a == "ambiguous" and f == "observed")


def test_a_close_rival_is_reported_ambiguous_not_scanned() -> None:
    """Prone leg raises are slow: lags next to the best fit within 10%. The full scan found
    the same offsets (the slow test above); auto stops at its budget and says how close."""
    kps, cams = recorded("prone", 1, 3, trial_offsets(1, "prone", 3))
    auto = synchronize_calibrated(kps, cams, SyncConfig(method="auto"))
    assert auto.status == ("reference", "ambiguous", "ambiguous")
    assert all(1.05 <= m < SyncConfig().clear_margin for m in auto.peak_margin[1:])
    assert auto.lags_evaluated[1:] == (MAX_LAGS_EVALUATED, MAX_LAGS_EVALUATED)


def test_auto_on_in_step_cameras_stops_near_lag_zero() -> None:
    kps, cams = recorded("walk", 3, 3, (0, 0, 0))
    auto = synchronize_calibrated(kps, cams)
    assert auto.offsets_frames == (0, 0, 0)
    assert auto.status == ("reference", "observed", "observed")
    assert all(m > 1.3 for m in auto.peak_margin[1:])  # how sure: rivals >= 30% worse
    assert max(auto.lags_evaluated) <= 20  # of the 121 a full scan triangulates


def test_none_takes_lag_zero_and_reports_the_error_there() -> None:
    kps, cams = recorded("walk", 3, 2, (0, 4))
    none = synchronize_calibrated(kps, cams, SyncConfig(method="none"))
    assert none.offsets_frames == (0, 0) and none.status == ("reference", "assumed")
    assert none.lags_evaluated == (0, 1)
    synced = synchronize_calibrated(kps, cams)
    assert synced.offsets_frames == (0, 4)
    assert none.reprojection_px[1] > 2 * synced.reprojection_px[1]  # the 4-frame lag shows


@pytest.mark.parametrize("method", ["auto", "none"])
def test_a_12_frame_still_trial_takes_lag_zero(method: str) -> None:
    kps, cams = recorded("static", 4, 2, (0, 0), duration_s=1.0)
    short = [k[:12] for k in kps]
    result = synchronize_calibrated(short, cams, SyncConfig(method=method))
    assert result.offsets_frames == (0, 0)
    assert result.status[1] == ("short" if method == "auto" else "assumed")
    assert result.common_span == ((0, 12), (0, 12))


def test_the_full_scan_still_refuses_a_12_frame_trial() -> None:
    kps, cams = recorded("static", 4, 2, (0, 0), duration_s=1.0)
    with pytest.raises(SyncError, match="set sync to 'none'"):
        synchronize_calibrated([k[:12] for k in kps], cams, SyncConfig(method="reprojection"))


def test_unknown_method_is_refused() -> None:
    with pytest.raises(SyncError, match="auto, none, reprojection"):
        SyncConfig(method="fast")  # type: ignore[arg-type]
