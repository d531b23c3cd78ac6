"""The real ONNX path: tiny models whose outputs peak where coloured disks are."""

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import FrameError, PoseModelError
from pipeline.pose.cards import PoseModelCard, add_detector_model
from pipeline.pose.layouts import COCO_17
from pipeline.pose.topdown import PoseConfig, TopDownPoseEstimator
from pipeline.synthetic import pose_scenes as synthetic

Register = Callable[..., PoseModelCard]
Scenes = tuple[list[np.ndarray], np.ndarray]


def errors_px(keypoints: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(keypoints[..., :2] - truth, axis=-1)


@pytest.mark.parametrize("kind", ["heatmap", "simcc"])
def test_recovers_disk_centres(kind: str, register: Register, scenes: Scenes) -> None:
    frames, truth = scenes
    result = TopDownPoseEstimator(register(kind), PoseConfig(batch_size=3)).estimate(iter(frames))
    assert result.keypoints.shape == (4, 17, 3) and result.layout is COCO_17
    assert result.source == f"tiny-{kind}@1"
    err = errors_px(result.keypoints, truth)
    assert err.max() < 1.0, err.max()
    assert (result.keypoints[..., 2] > 0.5).all()
    np.testing.assert_allclose(result.boxes, [[0, 0, 240, 320]] * 4)


def test_subpixel_refinement_beats_argmax(register: Register, scenes: Scenes) -> None:
    frames, truth = scenes
    card = register("heatmap")
    err = {
        refine: errors_px(
            TopDownPoseEstimator(card, PoseConfig(refine=refine)).estimate(frames).keypoints, truth
        ).mean()
        for refine in ("none", "quadratic", "dark")
    }
    assert err["dark"] < 0.4 and err["quadratic"] < 0.4 and err["none"] > 1.0, err


def test_constant_model_fails_the_accuracy_check(register: Register, scenes: Scenes) -> None:
    frames, truth = scenes
    result = TopDownPoseEstimator(register("constant")).estimate(frames)
    assert np.nanmin(errors_px(result.keypoints, truth)) > 10.0


@pytest.mark.parametrize("kind", ["heatmap", "simcc"])
def test_flip_test_on_a_symmetric_model(kind: str, register: Register, scenes: Scenes) -> None:
    frames, truth = scenes
    card = register(kind)
    plain = TopDownPoseEstimator(card).estimate(frames).keypoints
    flipped = TopDownPoseEstimator(card, PoseConfig(flip_test=True)).estimate(frames).keypoints
    assert errors_px(flipped, plain[..., :2]).max() < 0.3
    assert errors_px(flipped, truth).max() < 1.0
    # without the flip pairs, left and right get averaged together
    unpaired = replace(card, flip_pairs=())
    wrong = TopDownPoseEstimator(unpaired, PoseConfig(flip_test=True)).estimate(frames).keypoints
    assert errors_px(wrong, truth).max() > 20.0


def test_batching_and_fixed_batch_axis(register: Register, scenes: Scenes) -> None:
    frames, _ = scenes
    ref = TopDownPoseEstimator(register("heatmap"), PoseConfig(batch_size=8)).estimate(frames)
    one = TopDownPoseEstimator(register("heatmap-b1"), PoseConfig(batch_size=3)).estimate(frames)
    np.testing.assert_allclose(one.keypoints, ref.keypoints, atol=1e-4)


def test_detector_crops_the_subject_not_the_bystander(
    register: Register, models_dir: Path, tmp_path: Path
) -> None:
    rng = np.random.default_rng(3)
    size = (640, 480)
    subject_box, bystander_box = (300.0, 60.0, 540.0, 460.0), (20.0, 200.0, 140.0, 400.0)
    frame, truth = synthetic.render_scene(COCO_17, subject_box, size, rng, radius=10)
    frame, _ = synthetic.render_scene(COCO_17, bystander_box, size, rng, radius=5, frame=frame)
    ratio = 320 / 640  # the detector letterboxes 640x480 into 320x320
    dets = np.array(
        [
            [*(np.array(bystander_box) * ratio), 0.95],
            [*(np.array(subject_box) * ratio), 0.9],
            [0, 0, 320, 240, 0.2],  # under the score threshold
        ]
    )
    det_path = synthetic.build_detector_model(tmp_path / "det.onnx", (320, 320), dets)
    detector = add_detector_model(det_path, "tiny-det", score_threshold=0.5)
    est = TopDownPoseEstimator(register("heatmap"), PoseConfig(), detector=detector)
    result = est.estimate([frame, frame])
    np.testing.assert_allclose(result.boxes, [subject_box] * 2, atol=1e-3)
    assert errors_px(result.keypoints, truth).max() < 1.0


def test_no_person_detected_gives_nan(register: Register, models_dir: Path, tmp_path: Path) -> None:
    det_path = synthetic.build_detector_model(
        tmp_path / "d.onnx", (320, 320), np.array([[0, 0, 9, 9, 0.1]])
    )
    detector = add_detector_model(det_path, "nobody", score_threshold=0.5)
    frames = [np.zeros((240, 320, 3), np.uint8)] * 2
    result = TopDownPoseEstimator(register("heatmap"), detector=detector).estimate(frames)
    assert np.isnan(result.keypoints[..., :2]).all() and (result.keypoints[..., 2] == 0).all()
    assert np.isnan(result.boxes).all()


def test_follow_keypoints_without_detector(register: Register, scenes: Scenes) -> None:
    frames, truth = scenes
    est = TopDownPoseEstimator(register("simcc"), PoseConfig(follow_keypoints=True))
    result = est.estimate(frames)
    assert errors_px(result.keypoints, truth).max() < 1.0
    assert result.boxes[1, 0] > 0  # frames after the first are cropped around the keypoints


def test_bad_frames_and_changed_model(register: Register, scenes: Scenes) -> None:
    card = register("heatmap")
    with pytest.raises(FrameError, match="frame 1"):
        TopDownPoseEstimator(card).estimate([scenes[0][0], np.zeros((5, 5), np.uint8)])
    with pytest.raises(PoseModelError, match="layout halpe-26"):
        TopDownPoseEstimator(replace(card, layout="halpe-26", flip_pairs=())).estimate(scenes[0])
