"""BlazePose (fetched by `markerflow models fetch`) on frames of the real demo recording."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.errors import PoseError
from pipeline.markers import KEYPOINTS
from pipeline.pose.blazepose import BlazePoseConfig, BlazePoseEstimator
from pipeline.pose.cards import get_detector_model, get_pose_model
from pipeline.pose.topdown import PoseConfig, TopDownPoseEstimator
from tests.demo_videos import demo_frames

pytestmark = [pytest.mark.integration, pytest.mark.slow]
J = {name: i for i, name in enumerate(KEYPOINTS)}


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    return demo_frames("cam01", tuple(range(0, 24, 2)))


def test_card_says_what_it_is() -> None:
    card = get_pose_model("blazepose-full")
    assert card.output == "blazepose" and card.layout == "blazepose-33"
    assert card.license == "Apache-2.0" and "Google" in card.attribution
    assert card.converter.startswith("markerflow-tflite-onnx-")
    assert "derived, not detected" in card.notes
    detector = get_detector_model(card.detector)
    assert detector.output == "blazepose-ssd" and detector.input_size == (224, 224)


def test_auto_runs_blazepose_on_real_video(frames: list[np.ndarray]) -> None:
    # What `--pose auto` builds (pipeline.run.process): the registered model's card, as is.
    result = TopDownPoseEstimator(get_pose_model()).estimate(iter(frames))
    assert result.keypoints.shape == (len(frames), 35, 3)
    assert "RSmallToe, LSmallToe derived" in result.source
    kp = result.to_markerflow()
    body = kp[:, : J["LBigToe"] + 1]
    assert np.isfinite(body[..., 0]).all()  # every keypoint in every frame
    assert body[..., 2].mean() > 0.8
    # On the body: head-to-foot order, within the subject's half of the frame
    neck, hip, ankle = (kp[:, J[n], 1] for n in ("Neck", "midHip", "RAnkle"))
    assert (neck < hip).all() and (hip < ankle).all()
    h = frames[0].shape[0]
    assert 0.15 * h < np.median(ankle - neck) < 0.6 * h
    # The person on the left (a bystander) is not tracked: the subject is the large one
    assert np.median(kp[:, J["midHip"], 0]) > 0.3 * frames[0].shape[1]


def test_turned_frames_give_the_same_keypoints(frames: list[np.ndarray]) -> None:
    # A person lying sideways (the frame turned 90 degrees) is cropped along the torso, so
    # the keypoints are those of the upright frame, turned: within 3% of the body's height.
    est = BlazePoseEstimator(get_pose_model("blazepose-full"))
    upright = est.estimate(frames[:4]).keypoints
    turned = est.estimate([cv2.rotate(f, cv2.ROTATE_90_CLOCKWISE) for f in frames[:4]]).keypoints
    h = frames[0].shape[0]
    back = np.stack([turned[..., 1], h - 1 - turned[..., 0]], axis=-1)  # undo the turn
    body = slice(11, 33)  # shoulders to feet
    gap = np.linalg.norm(back[:, body] - upright[:, body, :2], axis=-1)
    height = np.ptp(upright[:, body, 1], axis=1).mean()
    assert np.median(gap) < 0.03 * height


def test_empty_frames_lose_and_find_the_subject(frames: list[np.ndarray]) -> None:
    black = np.zeros_like(frames[0])
    est = BlazePoseEstimator(get_pose_model("blazepose-full"))
    kp = est.estimate([frames[0], black, black, frames[1]]).keypoints
    assert np.isfinite(kp[[0, 3], :33, 0]).all()
    assert np.isnan(kp[[1, 2], :, 0]).all() and (kp[[1, 2], :, 2] == 0).all()


def test_regression_and_heatmap_decodings_agree_closely(frames: list[np.ndarray]) -> None:
    card = get_pose_model("blazepose-full")
    a = BlazePoseEstimator(card, BlazePoseConfig(decoding="regression")).estimate(frames[:3])
    b = BlazePoseEstimator(card, BlazePoseConfig(decoding="heatmap")).estimate(frames[:3])
    gap = np.linalg.norm(a.keypoints[:, :33, :2] - b.keypoints[:, :33, :2], axis=-1)
    assert 0 < np.median(gap) < 20  # a refinement of a few pixels, not another answer


def test_bad_settings_are_refused() -> None:
    card = get_pose_model("blazepose-full")
    with pytest.raises(PoseError, match="decoding"):
        BlazePoseEstimator(card, BlazePoseConfig(decoding="argmax"))  # type: ignore[arg-type]
    with pytest.raises(PoseError, match="presence_threshold"):
        TopDownPoseEstimator(card, PoseConfig(blazepose=BlazePoseConfig(presence_threshold=1.5)))
