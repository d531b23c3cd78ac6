"""Marker enhancer: the OpenCap contract, gap handling and validation, on the real v0.3 ONNX
(and our own model, which must honour the same contract)."""

import numpy as np
import onnxruntime as ort
import pytest

from models.registry import load_registry
from pipeline.enhancement.enhancer import enhance, load_enhancer
from pipeline.errors import InsufficientDataError, MissingKeypointsError, SubjectError
from pipeline.markers import ANATOMICAL_MARKERS, BODY_FEATURES, BODY_RESPONSES, KEYPOINTS
from pipeline.onnx_providers import providers
from pipeline.stage_configs import EnhancerConfig
from pipeline.trajectories import MarkerTrajectories

V03 = EnhancerConfig(model="opencap-v0.3")

# A standing pose, metres, Y up, facing +X, right side at +Z.
STANDING = {
    "Neck": (0.0, 1.45, 0.0),
    "RShoulder": (0.0, 1.42, 0.18),
    "LShoulder": (0.0, 1.42, -0.18),
    "RElbow": (0.0, 1.15, 0.22),
    "LElbow": (0.0, 1.15, -0.22),
    "RWrist": (0.0, 0.9, 0.24),
    "LWrist": (0.0, 0.9, -0.24),
    "midHip": (0.0, 0.93, 0.0),
    "RHip": (0.0, 0.93, 0.09),
    "LHip": (0.0, 0.93, -0.09),
    "RKnee": (0.0, 0.5, 0.1),
    "LKnee": (0.0, 0.5, -0.1),
    "RAnkle": (0.0, 0.08, 0.1),
    "LAnkle": (0.0, 0.08, -0.1),
    "RHeel": (-0.05, 0.03, 0.1),
    "LHeel": (-0.05, 0.03, -0.1),
    "RSmallToe": (0.15, 0.02, 0.14),
    "LSmallToe": (0.15, 0.02, -0.14),
    "RBigToe": (0.17, 0.02, 0.08),
    "LBigToe": (0.17, 0.02, -0.08),
}


def _keypoints(n_frames: int = 90, seed: int = 0) -> MarkerTrajectories:
    rng = np.random.default_rng(seed)
    base = np.array([STANDING[k] for k in KEYPOINTS])
    sway = 0.02 * np.sin(np.linspace(0, 4 * np.pi, n_frames))[:, None, None] * [1, 0, 0]
    pos = base[None] + sway + rng.normal(0, 0.003, (n_frames, len(KEYPOINTS), 3))
    return MarkerTrajectories.from_array(KEYPOINTS, pos, 60.0)


def test_shapes_names_and_anatomy() -> None:
    res = enhance(_keypoints(), 1.75, 70.0, V03)
    assert res.markers.names == ANATOMICAL_MARKERS
    assert res.markers.positions.shape == (90, 43, 3)
    assert res.valid.all() and np.isfinite(res.markers.positions).all()
    m = res.markers.positions.mean(axis=0)
    idx = {n: i for i, n in enumerate(ANATOMICAL_MARKERS)}
    # Facing +X: ASIS in front of PSIS; lateral knee further right than medial knee.
    assert m[idx["r.ASIS_study"], 0] > m[idx["r.PSIS_study"], 0] + 0.05
    assert m[idx["r_knee_study"], 2] > m[idx["r_mknee_study"], 2] + 0.05
    assert m[idx["L_knee_study"], 2] < m[idx["L_mknee_study"], 2] - 0.05
    assert m[idx["C7_study"], 1] > m[idx["RHJC_study"], 1] + 0.4


def test_matches_the_contract_computed_by_hand() -> None:
    """Recompute the body model with raw onnxruntime, step by step, and compare."""
    kp = _keypoints(40)
    res = enhance(kp, 1.8, 80.0, V03)
    entry = load_registry().get("opencap-v0.3")
    x = kp.select(BODY_FEATURES).positions
    root = (kp.marker("RHip") + kp.marker("LHip"))[:, None] / 2
    feats = ((x - root) / 1.8).reshape(40, -1)
    feats = np.concatenate([feats, np.full((40, 1), 1.8), np.full((40, 1), 80.0)], axis=1)
    feats = (feats - np.load(entry.file("body/mean.npy"))) / np.load(entry.file("body/std.npy"))
    sess = ort.InferenceSession(str(entry.file("body/model.onnx")), providers=providers())
    y = sess.run(None, {sess.get_inputs()[0].name: feats[None].astype(np.float32)})[0][0]
    expected = y.reshape(40, 35, 3) * 1.8 + root
    got = res.markers.select(BODY_RESPONSES).positions
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_translation_equivariant() -> None:
    kp = _keypoints(30)
    shift = np.array([3.0, 0.0, -2.0])
    moved = MarkerTrajectories(kp.names, kp.positions + shift, kp.rate_hz, kp.times)
    a = enhance(kp, 1.7, 65.0, V03).markers.positions
    b = enhance(moved, 1.7, 65.0, V03).markers.positions
    np.testing.assert_allclose(b - shift, a, atol=1e-5)


def test_short_gap_interpolated_long_gap_segmented() -> None:
    kp = _keypoints(120)
    pos = kp.positions.copy()
    pos[30:34, KEYPOINTS.index("RKnee")] = np.nan  # 4 frames < 0.2 s: filled
    pos[60:80, KEYPOINTS.index("LAnkle")] = np.nan  # 20 frames: a real gap
    gappy = MarkerTrajectories(kp.names, pos, kp.rate_hz, kp.times)
    res = enhance(gappy, 1.75, 70.0, EnhancerConfig(model="opencap-v0.3", max_gap_s=0.1))
    assert list(res.filled_frames) == [30, 31, 32, 33]
    assert list(res.invalid_frames) == list(range(60, 80))
    assert res.segments["body"] == [(0, 60), (80, 120)]
    assert res.segments["arm"] == [(0, 120)]
    body = res.markers.select(BODY_RESPONSES).positions
    assert np.isnan(body[60:80]).all()
    assert np.isfinite(body[80:]).all()
    # Arm markers do not depend on the ankle, so they stay valid through the body gap.
    assert np.isfinite(res.markers.positions[60:80, 35:]).all()
    # The segment after the gap is enhanced on its own: same as enhancing it alone.
    alone = enhance(
        gappy.frames(80, 120), 1.75, 70.0, EnhancerConfig(model="opencap-v0.3", max_gap_s=0.1)
    )
    np.testing.assert_allclose(body[80:], alone.markers.select(BODY_RESPONSES).positions, atol=1e-6)


def test_validation_errors_name_the_problem() -> None:
    kp = _keypoints(30)
    with pytest.raises(SubjectError, match="height 175"):
        enhance(kp, 175.0, 70.0, V03)
    with pytest.raises(SubjectError, match="mass 5"):
        enhance(kp, 1.75, 5.0, V03)
    with pytest.raises(MissingKeypointsError, match="RBigToe"):
        enhance(kp.select([n for n in KEYPOINTS if n != "RBigToe"]), 1.75, 70.0, V03)
    with pytest.raises(InsufficientDataError, match="only 9 of 9"):
        enhance(kp.frames(0, 9), 1.75, 70.0, V03)


def test_sessions_cached_per_thread_count_on_the_chosen_providers() -> None:
    a = load_enhancer("opencap-v0.3")
    b = load_enhancer("opencap-v0.3")
    assert a.body.session is b.body.session and a.arm.session is b.arm.session
    assert a.body.session.get_providers() == providers()
    assert a.body.session.get_session_options().intra_op_num_threads == 1
    two = load_enhancer("opencap-v0.3", intra_op_threads=2)
    assert two.body.session is not a.body.session
    assert two.body.session.get_session_options().intra_op_num_threads == 2


def test_providers_prefer_cuda_and_fall_back_to_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    gpu = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]
    monkeypatch.setattr(ort, "get_available_providers", lambda: gpu)
    assert providers() == ["CUDAExecutionProvider", "CPUExecutionProvider"]
    monkeypatch.setattr(ort, "get_available_providers", lambda: ["AzureExecutionProvider"])
    assert providers() == ["CPUExecutionProvider"]


def test_our_model_honours_the_same_contract() -> None:
    kp = _keypoints(30)
    ours = EnhancerConfig(model="markerflow-lstm")
    res = enhance(kp, 1.75, 70.0, ours)
    assert res.model == "markerflow-lstm"
    assert res.markers.positions.shape == (30, 43, 3) and res.valid.all()
    shift = np.array([1.0, 0.0, 2.0])
    moved = MarkerTrajectories(kp.names, kp.positions + shift, kp.rate_hz, kp.times)
    np.testing.assert_allclose(
        enhance(moved, 1.75, 70.0, ours).markers.positions - shift,
        res.markers.positions,
        atol=1e-5,
    )


def test_the_default_is_v03_for_every_layout_it_covers() -> None:
    """Issue 12: ours lost on real detectors' keypoints, so v0.3 stays the default."""
    from models.registry import load_registry
    from pipeline.enhancement.choice import default_enhancer
    from pipeline.pose.layouts import LAYOUTS, to_markerflow
    from pipeline.stage_configs import DEFAULT_ENHANCER, DEFAULT_ENHANCERS

    registered = {e.name for e in load_registry().of_kind("enhancer")}
    assert set(DEFAULT_ENHANCERS.values()) <= registered
    for name, layout in LAYOUTS.items():
        kp = to_markerflow(np.ones((1, layout.n_keypoints, 3)), layout)
        covered = bool(np.isfinite(kp).all())  # every one of the 20 keypoints comes through
        assert (name in DEFAULT_ENHANCERS) == covered, name
    assert default_enhancer("halpe-26") == DEFAULT_ENHANCERS["halpe-26"] == "opencap-v0.3"
    assert default_enhancer(None) == default_enhancer("coco-17") == DEFAULT_ENHANCER
    res = enhance(_keypoints(30), 1.75, 70.0)
    assert res.model == DEFAULT_ENHANCER == "opencap-v0.3"
