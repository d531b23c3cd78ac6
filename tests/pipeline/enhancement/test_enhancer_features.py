"""The enhancer's per-model feature set: declared by the enhancer, checked against its files,
and honoured by pipeline.enhancement.enhancer (issue 10: BlazePose has no small toe)."""

import json
import shutil
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from models.registry import load_registry
from pipeline.enhancement.choice import default_enhancer
from pipeline.enhancement.enhancer import (
    derived_inputs,
    enhance,
    load_enhancer,
    needed_keypoints,
    providers,
)
from pipeline.errors import FeatureSetError, MissingKeypointsError
from pipeline.markers import (
    ARM_FEATURES,
    ARM_RESPONSES,
    BODY_RESPONSES,
    DEFAULT_FEATURES,
    FEATURE_SETS,
    KEYPOINTS,
    feature_set,
)
from pipeline.stage_configs import DEFAULT_ENHANCER, DEFAULT_ENHANCERS, EnhancerConfig
from pipeline.trajectories import MarkerTrajectories
from tests.pipeline.enhancement.test_enhancer import _keypoints
from training.evaluate import local_enhancer

NO_TOE = "body-13-no-small-toe"
BLAZEPOSE_MODEL = "markerflow-lstm-blazepose"
#: The body keypoints every enhancer read before feature sets existed (the old BODY_FEATURES).
BODY_15 = (
    "Neck",
    "RShoulder",
    "LShoulder",
    "RHip",
    "LHip",
    "RKnee",
    "LKnee",
    "RAnkle",
    "LAnkle",
    "RHeel",
    "LHeel",
    "RSmallToe",
    "LSmallToe",
    "RBigToe",
    "LBigToe",
)


def test_feature_sets() -> None:
    assert feature_set(DEFAULT_FEATURES) == BODY_15
    assert feature_set(NO_TOE) == tuple(n for n in BODY_15 if "SmallToe" not in n)
    with pytest.raises(FeatureSetError, match="unknown feature set 'body-99'.*body-15"):
        feature_set("body-99")


def _by_hand(name: str, kp: MarkerTrajectories, height: float, mass: float) -> np.ndarray:
    """The OpenCap contract on raw onnxruntime with the old fixed keypoint lists."""
    entry = load_registry().get(name)
    root = (kp.marker("RHip") + kp.marker("LHip"))[:, None] / 2
    out = []
    for part, names, n_out in (("body", BODY_15, 35), ("arm", ARM_FEATURES, 8)):
        x = ((kp.select(names).positions - root) / height).reshape(kp.n_frames, -1)
        extra = np.tile([height, mass], (kp.n_frames, 1))
        x = np.concatenate([x, extra], axis=1)
        x = (x - np.load(entry.file(f"{part}/mean.npy"))) / np.load(entry.file(f"{part}/std.npy"))
        sess = ort.InferenceSession(str(entry.file(f"{part}/model.onnx")), providers=providers())
        y = sess.run(None, {sess.get_inputs()[0].name: x[None].astype(np.float32)})[0][0]
        out.append(y.reshape(kp.n_frames, n_out, 3) * height + root)
    return np.concatenate(out, axis=1)


@pytest.mark.parametrize("name", ["opencap-v0.3", "markerflow-lstm"])
def test_existing_enhancers_keep_their_features_and_outputs(name: str) -> None:
    enh = load_enhancer(name)
    assert enh.features == DEFAULT_FEATURES
    assert enh.body.features == BODY_15 and enh.arm.features == ARM_FEATURES
    kp = _keypoints(50, seed=3)
    res = enhance(kp, 1.72, 68.0, EnhancerConfig(model=name))
    assert res.features == DEFAULT_FEATURES
    got = res.markers.select(BODY_RESPONSES + ARM_RESPONSES).positions
    np.testing.assert_allclose(got, _by_hand(name, kp, 1.72, 68.0), atol=1e-5)


def _copy_model(name: str, dest: Path, features: str | None) -> Path:
    entry = load_registry().get(name)
    for part in ("body", "arm"):
        (dest / part).mkdir(parents=True)
        for f in ("model.onnx", "mean.npy", "std.npy"):
            shutil.copy(entry.file(f"{part}/{f}"), dest / part / f)
    if features is not None:
        (dest / "card.json").write_text(json.dumps({"features": features}))
    return dest


def test_a_model_whose_widths_disagree_with_its_features_fails_clearly(tmp_path: Path) -> None:
    folder = _copy_model("opencap-v0.3", tmp_path / "m", NO_TOE)
    with pytest.raises(FeatureSetError, match="mean/std have .*47.* needs 41"):
        local_enhancer(folder, "wrong", "0")
    # mean/std of the declared width, ONNX still 47 wide: the ONNX check names it.
    for f in ("mean.npy", "std.npy"):
        np.save(folder / "body" / f, np.load(folder / "body" / f)[6:])
    with pytest.raises(FeatureSetError, match="model.onnx takes 47 inputs.*needs 41"):
        local_enhancer(folder, "wrong", "0")
    with pytest.raises(FeatureSetError, match="unknown feature set"):
        local_enhancer(folder, "wrong", "0", features="body-99")


def test_a_folder_without_a_card_feature_is_body_15(tmp_path: Path) -> None:
    enh = local_enhancer(_copy_model("markerflow-lstm", tmp_path / "m", None), "x", "0")
    assert enh.features == DEFAULT_FEATURES and enh.body.features == BODY_15


def _blazepose_keypoints(n_frames: int = 40) -> MarkerTrajectories:
    """Keypoints as BlazePose detects them: no small toes at all (none derived)."""
    kp = _keypoints(n_frames, seed=5)
    return kp.select(tuple(n for n in KEYPOINTS if "SmallToe" not in n))


def test_the_no_toe_model_runs_on_blazepose_keypoints_without_derived_toes() -> None:
    kp = _blazepose_keypoints()
    res = enhance(kp, 1.75, 70.0, EnhancerConfig(model=BLAZEPOSE_MODEL))
    assert res.features == NO_TOE and res.model == BLAZEPOSE_MODEL
    assert res.valid.all() and np.isfinite(res.markers.positions).all()
    # Small toes, when present, are not read: the same markers either way.
    full = _keypoints(40, seed=5)
    same = enhance(full, 1.75, 70.0, EnhancerConfig(model=BLAZEPOSE_MODEL))
    np.testing.assert_allclose(same.markers.positions, res.markers.positions, atol=1e-6)
    # A body-15 model refuses them, naming the small toe rather than making one up.
    with pytest.raises(MissingKeypointsError, match="RSmallToe, LSmallToe"):
        enhance(kp, 1.75, 70.0, EnhancerConfig(model="opencap-v0.3"))


def test_enhancers_declare_the_keypoints_they_need() -> None:
    for entry in load_registry().of_kind("enhancer"):
        assert (entry.features or DEFAULT_FEATURES) in FEATURE_SETS
    assert "RSmallToe" in needed_keypoints("opencap-v0.3")
    assert "RSmallToe" not in needed_keypoints(BLAZEPOSE_MODEL)
    assert derived_inputs("opencap-v0.3", "blazepose-33") == ("RSmallToe", "LSmallToe")
    assert derived_inputs(BLAZEPOSE_MODEL, "blazepose-33") == ()
    assert derived_inputs("opencap-v0.3", "body-25") == ()


def test_each_layouts_default_is_installed_and_fed_by_the_layout() -> None:
    from pipeline.pose.layouts import LAYOUTS, to_markerflow

    for layout, name in DEFAULT_ENHANCERS.items():
        assert load_registry().get(name, "enhancer").installed()
        assert default_enhancer(layout) == name
        lay = LAYOUTS[layout]
        kp = to_markerflow(np.ones((1, lay.n_keypoints, 3)), lay)[0]
        have = {k for k, v in zip(KEYPOINTS, kp, strict=True) if np.isfinite(v).all()}
        assert set(needed_keypoints(name)) <= have, layout
    assert default_enhancer(None) == DEFAULT_ENHANCER
