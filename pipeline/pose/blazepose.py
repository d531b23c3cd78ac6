"""BlazePose GHUM as a markerflow pose estimator (MediaPipe's tracking scheme, in ONNX).

Per frame: a torso-rotated crop (:mod:`~pipeline.pose.blazepose_roi`), the landmark model,
decoding (:mod:`~pipeline.pose.blazepose_decoding`) and the crop's inverse back to image
pixels. The crop comes from the person detector on the first frame and whenever the
subject is lost (the pose presence flag below ``presence_threshold``), and from the
previous frame's landmarks otherwise; among several detected people the subject is chosen
by :func:`~pipeline.pose.tracking.track_step` (largest first, then continuity). Because a
frame's crop depends on the previous frame's landmarks, frames run one at a time; the
pre/post functions are batched all the same.

The small toes, which BlazePose lacks, are derived (``Layout.derived`` says how) and the
:class:`~pipeline.pose.result.PoseResult`'s ``source`` says so.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import onnxruntime as ort

from pipeline.errors import PoseError, PoseModelError
from pipeline.pose.blazepose_decoding import (
    N_BODY,
    N_LANDMARKS,
    ROI_LANDMARKS,
    Decoding,
    decode_detector,
    decode_landmarks,
    derive_small_toes,
    ssd_anchor_centers,
)
from pipeline.pose.blazepose_roi import (
    frame_rois,
    model_to_image,
    preprocess_rois,
    roi_boxes,
    roi_from_points,
)
from pipeline.pose.cards import DetectorCard, PoseModelCard, get_detector_model
from pipeline.pose.layouts import get_layout
from pipeline.pose.onnx_sessions import run_batched, verified_session
from pipeline.pose.preprocessing import check_frame
from pipeline.pose.result import PoseResult
from pipeline.pose.tracking import TrackingConfig, TrackState, boxes_from_keypoints, track_step

LANDMARK_OUTPUTS = ("landmarks", "presence", "heatmap")
DETECTOR_OUTPUTS = ("boxes", "scores")


@dataclass(frozen=True)
class BlazePoseConfig:
    #: "heatmap" (MediaPipe's refinement of the regressed landmarks toward the heatmap's
    #: local mean where it is confident) or "regression" (the coordinates as regressed).
    #: Heatmap won on the real 4-camera demo: median reprojection error 15.2 vs 18.6 px
    #: (4 cameras, no view dropped), 7.7 vs 8.9 px (mean over the 6 pairs).
    decoding: Decoding = "heatmap"
    #: Below this pose presence (0-1), the frame has no subject and the detector runs again.
    presence_threshold: float = 0.5
    #: Keypoints at or below this confidence come out as (NaN, NaN, 0).
    keypoint_threshold: float = 0.0
    intra_op_threads: int = 1
    tracking: TrackingConfig = field(default_factory=TrackingConfig)


def _outputs(session: ort.InferenceSession, names: tuple[str, ...], model: str) -> list[int]:
    have = [o.name for o in session.get_outputs()]
    missing = [n for n in names if n not in have]
    if missing:
        raise PoseModelError(
            f"{model} lacks outputs {missing} (has {have}); run `markerflow models fetch --force`"
        )
    return [have.index(n) for n in names]


def postprocess_landmarks(
    outputs: list[np.ndarray],
    to_image: np.ndarray,
    input_size: int,
    config: BlazePoseConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Landmark-model outputs for ``B`` crops -> keypoints, next ROIs and presence.

    ``outputs`` are ``(B, 195)`` landmarks, ``(B, 1)`` presence and ``(B, 39, 64, 64)``
    heatmaps; ``to_image`` the crops' ``(B, 2, 3)`` affines. Returns ``(B, 35, 3)`` x, y
    (image pixels), confidence in the ``blazepose-33`` layout, ``(B, 4)`` ROIs for the
    next frame, and ``(B,)`` pose presence.
    """
    raw, presence, heatmaps = outputs
    lm = decode_landmarks(raw, heatmaps, input_size, config.decoding)
    toes = derive_small_toes(lm)
    points = np.concatenate([lm[..., :2], toes[..., :2]], axis=1)
    points = model_to_image(points, to_image)
    conf = np.concatenate([lm[:, :N_BODY, 3], toes[..., 2]], axis=1)
    kp = np.concatenate([points[:, :N_BODY], points[:, N_LANDMARKS:]], axis=1)
    kp = np.concatenate([kp, conf[..., None]], axis=-1)
    missing = ~(kp[..., 2] > config.keypoint_threshold) | ~np.isfinite(kp[..., :2]).all(-1)
    kp[missing] = (np.nan, np.nan, 0.0)
    hip, top = (points[:, i] for i in ROI_LANDMARKS)
    return kp, roi_from_points(hip, top), presence.reshape(-1).astype(float)


class BlazePoseEstimator:
    """:class:`~pipeline.pose.result.PoseEstimator` over BlazePose's ONNX landmark model.

    ``detector`` defaults to the card's own (``card.detector``, e.g. ``blazepose-detector``).
    """

    def __init__(
        self,
        card: PoseModelCard,
        config: BlazePoseConfig = BlazePoseConfig(),
        detector: DetectorCard | None = None,
    ) -> None:
        if card.output != "blazepose":
            raise PoseError(f"{card.name} is a {card.output} model, not a BlazePose one")
        if config.decoding not in ("regression", "heatmap"):
            raise PoseError(f"decoding {config.decoding!r} must be 'regression' or 'heatmap'")
        if not 0.0 <= config.presence_threshold < 1.0:
            raise PoseError(f"presence_threshold {config.presence_threshold} must be in [0, 1)")
        if detector is None:
            if not card.detector:
                raise PoseModelError(f"{card.name}'s card names no person detector")
            detector = get_detector_model(card.detector)
        self.card, self.config, self.detector = card, config, detector
        self.layout = get_layout(card.layout)
        self.anchors = ssd_anchor_centers()

    def session_of(self, card: PoseModelCard | DetectorCard) -> ort.InferenceSession:
        """The process-wide session of the landmark model or the detector (checked by sha256)."""
        return verified_session(card.model_path(), card.sha256, self.config.intra_op_threads)

    def detect(self, frame: np.ndarray, state: TrackState) -> tuple[np.ndarray | None, TrackState]:
        """The subject's ROI ``(4,)`` in one frame from the detector (None: nobody found)."""
        session = self.session_of(self.detector)
        size = self.detector.input_size[0]
        x, to_image = preprocess_rois(
            [frame], frame_rois([frame.shape[1::-1]]), size, self.detector.mean, self.detector.std
        )
        outs = run_batched(session, x, 1)
        ib, isc = _outputs(session, DETECTOR_OUTPUTS, self.detector.name)
        anchors = self.anchors
        if outs[ib].shape[1] != anchors.shape[0]:
            raise PoseModelError(
                f"{self.detector.name} gives {outs[ib].shape[1]} anchors, not {anchors.shape[0]}"
            )
        (boxes, kps, _), = decode_detector(
            outs[ib], outs[isc], anchors, self.detector.score_threshold, self.detector.nms_iou
        )  # fmt: skip
        if not len(boxes):
            return None, track_step(state, np.zeros((0, 4)), self.config.tracking)[1]
        points = model_to_image(kps[:, :2], to_image)
        rois = roi_from_points(points[:, 0], points[:, 1])
        idx, state = track_step(state, roi_boxes(rois), self.config.tracking)
        return (rois[idx] if idx >= 0 else None), state

    def landmarks(self, frames: list[np.ndarray], rois: np.ndarray) -> tuple[np.ndarray, ...]:
        """``B`` frames and their ``(B, 4)`` ROIs -> :func:`postprocess_landmarks`' outputs."""
        session = self.session_of(self.card)
        size = self.card.input_size[0]
        x, to_image = preprocess_rois(frames, rois, size, self.card.mean, self.card.std)
        outs = run_batched(session, x, len(frames))
        order = _outputs(session, LANDMARK_OUTPUTS, self.card.name)
        return postprocess_landmarks([outs[i] for i in order], to_image, size, self.config)

    def estimate(self, frames: Iterable[np.ndarray]) -> PoseResult:
        """``(H, W, 3)`` BGR uint8 frames -> :class:`PoseResult` of ``(T, 35, 3)`` keypoints."""
        k = self.layout.n_keypoints
        state, roi = TrackState(), None
        all_kp, all_boxes = [], []
        for t, frame in enumerate(frames):
            frame = check_frame(frame, t)
            kp = np.full((k, 3), np.nan)
            kp[:, 2] = 0.0
            box = np.full(4, np.nan)
            if roi is None:
                roi, state = self.detect(frame, state)
            if roi is not None:
                found, next_roi, presence = self.landmarks([frame], roi[None])
                if presence[0] >= self.config.presence_threshold:
                    kp = found[0]
                    box = boxes_from_keypoints(
                        kp[None], self.config.tracking.min_keypoint_confidence
                    )[0]
                    state = track_step(state, roi_boxes(next_roi), self.config.tracking)[1]
                    roi = next_roi[0]
                else:  # lost: the detector looks again next frame
                    state = track_step(state, np.zeros((0, 4)), self.config.tracking)[1]
                    roi = None
            all_kp.append(kp)
            all_boxes.append(box)
        derived = ", ".join(name for name, _ in self.layout.derived)
        return PoseResult(
            keypoints=np.array(all_kp).reshape(-1, k, 3),
            layout=self.layout,
            source=f"{self.card.name}@{self.card.version} ({derived} derived, not detected)",
            boxes=np.array(all_boxes).reshape(-1, 4),
        )
