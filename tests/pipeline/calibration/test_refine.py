"""Calibration refinement from the subject: a synthetic camera turned by 3 deg and moved by
5 cm from its calibration is found again, and the pairs with it triangulate near the truth."""

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.calibration.refine import (
    REFINED_CALIBRATION,
    refine_cameras,
    refine_if_asked,
)
from pipeline.camera import Camera, load_cameras
from pipeline.config import RunConfig
from pipeline.errors import CalibrationError, ConfigError, InputShapeError
from pipeline.markers import KEYPOINTS
from pipeline.run.pose_step import step_pose
from pipeline.run.process import step_triangulation
from pipeline.session import load_session
from pipeline.stage_configs import CalibrationConfig
from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial
from pipeline.triangulation.dlt import triangulate
from pipeline.uncertainty.views_file import VIEWS_FILE, view_cameras

MIN_CONF = 0.2
MOVED = 2  # cam2
SEGMENTS = [
    ("RHip", "RKnee"),
    ("RKnee", "RAnkle"),
    ("LHip", "LKnee"),
    ("LKnee", "LAnkle"),
    ("RShoulder", "RElbow"),
    ("LShoulder", "LElbow"),
    ("RHip", "LHip"),
    ("Neck", "midHip"),
]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(a @ b.T) - 1) / 2, -1.0, 1.0))))


def _moved(camera: Camera) -> Camera:
    """``camera`` as miscalibrated: turned 3 deg about a tilted axis, its centre 5 cm off."""
    axis = np.array([0.3, 1.0, 0.2])
    turn = Rotation.from_rotvec(np.deg2rad(3.0) * axis / np.linalg.norm(axis)).as_matrix()
    R = turn @ camera.R
    centre = camera.centre_m + np.array([0.03, 0.0, 0.04])  # 50 mm
    return camera.with_extrinsics(R, -R @ centre)


@cache
def _scene() -> tuple[list[Camera], list[Camera], np.ndarray, np.ndarray]:
    """(true cameras, calibrated cameras, keypoints ``(C, T, K, 3)``, truth ``(T, K, 3)``)."""
    true = list(virtual_rig(7, 4, (1920, 1080)).cameras)
    truth = synthesize_trial("walk", 7, duration_s=2.0).keypoints_clean.positions
    T, K, _ = truth.shape
    rng = np.random.default_rng(0)
    views = []
    for cam in true:
        uv = cam.project(truth.reshape(-1, 3)).reshape(T, K, 2)
        uv += rng.normal(0.0, 1.5, uv.shape)
        w, h = cam.image_size
        inside = (uv[..., 0] >= 0) & (uv[..., 0] < w) & (uv[..., 1] >= 0) & (uv[..., 1] < h)
        views.append(np.concatenate([uv, np.where(inside, 0.9, 0.0)[..., None]], axis=-1))
    calibrated = list(true)
    calibrated[MOVED] = _moved(true[MOVED])
    return true, calibrated, np.stack(views), truth


def _segment_error_deg(points: np.ndarray, truth: np.ndarray) -> float:
    """The worst segment's mean direction error (deg) over the frames, ``(T, K, 3)``."""
    worst = 0.0
    for a, b in SEGMENTS:
        i, j = KEYPOINTS.index(a), KEYPOINTS.index(b)
        got, want = points[:, j] - points[:, i], truth[:, j] - truth[:, i]
        ok = np.all(np.isfinite(got), axis=1)
        cos = np.sum(got[ok] * want[ok], 1) / np.linalg.norm(got[ok], axis=1)
        cos /= np.linalg.norm(want[ok], axis=1)
        worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean()))
    return worst


@pytest.mark.parametrize("move", ["all", "outliers"])
def test_a_moved_camera_is_recovered(move: str) -> None:
    true, calibrated, kp, _ = _scene()
    res = refine_if_asked(kp, calibrated, MIN_CONF, CalibrationConfig(refine="on", move=move))
    assert res.applied and res.report["outliers"] == ["cam2"]
    # The gauge is the calibration's own: its best cameras (true here) hold the world frame,
    # so the refined cameras compare to the true ones directly.
    for got, want in zip(res.cameras, true, strict=True):
        assert np.linalg.norm(got.centre_m - want.centre_m) < 0.005, got.name
        assert _angle_deg(got.R, want.R) < 0.3, got.name
    cam2 = res.report["per_camera"]["cam2"]
    assert cam2["role"] == "free"
    assert 45 < cam2["centre_moved_mm"] < 55 and 2.7 < cam2["rotated_deg"] < 3.3
    assert cam2["pairs_median_px_before"] > 10 * cam2["pairs_median_px_after"]
    assert cam2["pairs_median_px_after"] < 1.5  # the noise is 1.5 px per axis
    if move == "outliers":  # the others stay exactly as calibrated
        for c in (0, 1, 3):
            assert np.array_equal(res.cameras[c].R, calibrated[c].R)
            assert np.array_equal(res.cameras[c].t, calibrated[c].t)


def test_pairs_with_the_moved_camera_end_near_the_truth() -> None:
    """Each pair with the moved camera, triangulated with the refined cameras, against the
    same pair triangulated with the true ones (the same 2D noise, so what is left is the
    calibration's): segment directions within 1 deg (as calibrated: over 1 deg off), and
    keypoints as close to the truth as the true cameras get them, within 5 mm."""
    true, calibrated, kp, truth = _scene()
    refined = refine_cameras(kp, calibrated, MIN_CONF, CalibrationConfig(move="all")).cameras

    def pair_points(cams: list[Camera] | tuple[Camera, ...], pair: list[int]) -> np.ndarray:
        sub = kp[pair]
        return triangulate(
            sub[..., :2], sub[..., 2], [cams[i] for i in pair], MIN_CONF, None
        ).points

    def error_mm(points: np.ndarray) -> float:
        return float(1000 * np.nanmedian(np.linalg.norm(points - truth, axis=-1)))

    for other in (0, 1, 3):
        pair = [other, MOVED]
        ideal = pair_points(true, pair)
        before, after = pair_points(calibrated, pair), pair_points(refined, pair)
        assert _segment_error_deg(before, ideal) > 1.0
        assert error_mm(before) > 100.0
        assert _segment_error_deg(after, ideal) < 1.0, other
        assert error_mm(after) < error_mm(ideal) + 5.0, other


def test_the_prior_holds_what_two_noisy_views_barely_determine() -> None:
    """Two exactly calibrated cameras and 1.5 px of noise, four noise draws: the views alone
    move the second camera 13 mm on average, the prior keeps it under 5 mm."""
    true = list(virtual_rig(11, 2, (1280, 720)).cameras)
    truth = synthesize_trial("squat", 11, duration_s=3.0).keypoints_clean.positions
    T, K, _ = truth.shape
    with_prior, without = [], []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        kp = np.stack(
            [
                np.concatenate(
                    [
                        cam.project(truth.reshape(-1, 3)).reshape(T, K, 2)
                        + rng.normal(0.0, 1.5, (T, K, 2)),
                        np.full((T, K, 1), 0.9),
                    ],
                    axis=-1,
                )
                for cam in true
            ]
        )
        for out, cfg in (
            (with_prior, CalibrationConfig()),
            (without, CalibrationConfig(prior_mm=1e4, prior_deg=90.0)),
        ):
            res = refine_cameras(kp, true, MIN_CONF, cfg)
            out.append(res.report["per_camera"]["cam1"]["centre_moved_mm"])
    assert all(a < b for a, b in zip(with_prior, without, strict=True)), (with_prior, without)
    assert np.mean(with_prior) < 5.0 < 10.0 < np.mean(without), (with_prior, without)


def test_auto_leaves_a_good_rig_and_off_leaves_any() -> None:
    true, calibrated, kp, _ = _scene()
    auto = refine_if_asked(kp, true, MIN_CONF, CalibrationConfig(refine="auto"))
    assert not auto.applied and auto.cameras == tuple(true)
    assert "no camera reprojects 1.5x worse" in auto.report["reason"]
    off = refine_if_asked(kp, calibrated, MIN_CONF, CalibrationConfig(refine="off"))
    assert not off.applied and off.cameras == tuple(calibrated)
    assert off.report == {"mode": "off", "applied": False}
    triggered = refine_if_asked(kp, calibrated, MIN_CONF, CalibrationConfig(refine="auto"))
    assert triggered.applied and triggered.report["outliers"] == ["cam2"]


def test_auto_copes_with_a_blind_camera_and_never_fails_a_trial() -> None:
    true, calibrated, kp, _ = _scene()
    blind = kp.copy()
    blind[3, ..., 2] = 0.0  # cam3 saw nobody: it stays, and cam2 is still moved back
    res = refine_if_asked(blind, calibrated, MIN_CONF, CalibrationConfig(refine="auto"))
    assert res.applied and res.report["per_camera"]["cam3"]["role"] == "fixed"
    assert _angle_deg(res.cameras[MOVED].R, true[MOVED].R) < 0.3
    glimpse = kp.copy()
    glimpse[MOVED, 1:, :, 2] = 0.0  # cam2 seen on one frame only: too little to move it on
    auto = refine_if_asked(glimpse, calibrated, MIN_CONF, CalibrationConfig(refine="auto"))
    assert not auto.applied and auto.cameras == tuple(calibrated)
    assert "cam2 (" in auto.report["reason"] and "calibration.refine" in auto.report["reason"]
    with pytest.raises(CalibrationError, match=r"cam2 \("):
        refine_if_asked(glimpse, calibrated, MIN_CONF, CalibrationConfig(refine="on"))


def test_bad_input_gets_typed_errors() -> None:
    _, calibrated, kp, _ = _scene()
    with pytest.raises(InputShapeError, match=r"\(C, T, K, 3\)"):
        refine_cameras(kp[..., :2], calibrated, MIN_CONF)
    with pytest.raises(InputShapeError, match="3 camera views of keypoints but 4 cameras"):
        refine_cameras(kp[:3], calibrated, MIN_CONF)
    with pytest.raises(CalibrationError, match="set calibration.refine to 'off'"):
        refine_cameras(kp[:1], calibrated[:1], MIN_CONF)
    blind = kp.copy()
    blind[3, ..., 2] = 0.0  # cam3 saw nobody
    with pytest.raises(CalibrationError, match=r"cam3 \(0\).*calibration.refine to 'off'"):
        refine_cameras(blind, calibrated, MIN_CONF)
    with pytest.raises(ConfigError, match="calibration.refine: must be one of"):
        RunConfig.from_dict({"calibration": {"refine": "sometimes"}})
    with pytest.raises(ConfigError, match="calibration.trigger_ratio"):
        RunConfig.from_dict({"calibration": {"trigger_ratio": 0.5}})


def test_the_triangulation_step_refines_keeps_and_hands_on_the_cameras(tmp_path: Path) -> None:
    root = write_fault_session(
        tmp_path / "s", Faults(pan_deg={"cam2": 3.0}), n_cameras=4, noise_px=1.0, sync="none"
    )
    session = load_session(root)
    trial = session.trials[0]
    out = tmp_path / "out"
    for cam in session.camera_names:
        step_pose(session, trial, cam, out, RunConfig())
    on = RunConfig.from_dict({"calibration": {"refine": "auto"}})
    result = step_triangulation(session, trial, out, on)
    ref = result["calibration_refinement"]
    assert ref["applied"] and ref["outliers"] == ["cam2"]
    cam2 = ref["per_camera"]["cam2"]
    assert 2.5 < cam2["rotated_deg"] < 3.5
    assert cam2["pairs_median_px_after"] < cam2["pairs_median_px_before"] / 4
    # The report's own per-camera errors are those of the refined cameras.
    assert result["per_camera"]["cam2"]["pairs_median_px"] == pytest.approx(
        cam2["pairs_median_px_after"], rel=0.5
    )
    tdir = out / trial.name
    kept = load_cameras(tdir / REFINED_CALIBRATION)
    handed = view_cameras(tdir / VIEWS_FILE, session.cameras, list(session.camera_names))
    assert [c.name for c in kept] == list(session.camera_names)
    assert np.allclose(handed[2].R, kept[2].R) and not np.allclose(
        handed[2].R, session.cameras[2].R
    )
    off = step_triangulation(
        session, trial, out, RunConfig.from_dict({"calibration": {"refine": "off"}})
    )
    assert off["calibration_refinement"]["applied"] is False
    assert not (tdir / REFINED_CALIBRATION).exists()  # a rerun leaves no stale calibration
    as_session = view_cameras(tdir / VIEWS_FILE, session.cameras, list(session.camera_names))
    assert np.array_equal(as_session[2].R, session.cameras[2].R)
