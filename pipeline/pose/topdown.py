"""The production 2D pose path: ONNX top-down estimation (HRNet heatmaps or RTMPose SimCC).

Per frame: a subject box (person detector + tracking, the full frame, or the previous
frame's keypoints), an affine crop to the model input, mmpose's normalization, batched
inference (optionally with flip-test averaging), decoding, and the inverse affine back
to image pixels. Pre- and post-processing are pure functions; the estimator only wires
them to the sessions.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from itertools import islice

import numpy as np
import onnxruntime as ort

from pipeline.errors import PoseError, PoseModelError
from pipeline.pose.blazepose import BlazePoseConfig, BlazePoseEstimator
from pipeline.pose.cards import DetectorCard, PoseModelCard
from pipeline.pose.decoding import (
    Refine,
    decode_heatmaps,
    decode_simcc,
    flip_back_heatmaps,
    flip_back_simcc,
)
from pipeline.pose.detector import PersonDetector
from pipeline.pose.layouts import Layout, flip_indices, get_layout
from pipeline.pose.onnx_sessions import run_batched, verified_session
from pipeline.pose.preprocessing import (
    apply_affine,
    box_center_scale,
    check_frame,
    crop_transforms,
    fix_aspect_ratio,
    invert_affine,
    normalize,
    warp_crops,
)
from pipeline.pose.result import PoseResult
from pipeline.pose.signatures import check_pose_signature
from pipeline.pose.tracking import (
    TrackingConfig,
    TrackState,
    box_area,
    boxes_from_keypoints,
    track_step,
)


@dataclass(frozen=True)
class PoseConfig:
    #: Crops per inference call (the model's batch axis must be dynamic to use more than 1).
    batch_size: int = 8
    #: Average with the horizontally flipped crop (flip pairs swapped); twice the inference.
    flip_test: bool = False
    #: Sub-pixel refinement of heatmap maxima.
    refine: Refine = "dark"
    dark_kernel: int = 11
    #: Subject boxes are enlarged by this before cropping (mmpose's 1.25).
    box_padding: float = 1.25
    #: Keypoints at or below this confidence come out as (NaN, NaN, 0).
    keypoint_threshold: float = 0.0
    #: Without a detector: crop each frame around the previous frame's keypoints instead of
    #: the full frame (frames then run one at a time).
    follow_keypoints: bool = False
    #: Frames the last subject box is reused for when the detector loses the subject.
    coast_frames: int = 5
    intra_op_threads: int = 1
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    #: BlazePose cards (``output == "blazepose"``) only: see :class:`BlazePoseConfig`.
    blazepose: BlazePoseConfig = field(default_factory=BlazePoseConfig)


def preprocess_pose(
    frames: Sequence[np.ndarray], boxes: np.ndarray, card: PoseModelCard, padding: float = 1.25
) -> tuple[np.ndarray, np.ndarray]:
    """``B`` BGR frames and ``(B, 4)`` boxes -> ``(B, 3, h, w)`` float32 model input.

    Also returns the ``(B, 2, 3)`` affines that map image pixels onto the input.
    """
    center, scale = box_center_scale(boxes, padding)
    scale = fix_aspect_ratio(scale, card.input_size[0] / card.input_size[1])
    mats = crop_transforms(center, scale, card.input_size)
    crops = warp_crops(frames, mats, card.input_size)
    return normalize(crops, card.mean, card.std, rgb=True), mats


def postprocess_pose(
    outputs: list[np.ndarray],
    mats: np.ndarray,
    card: PoseModelCard,
    layout: Layout,
    config: PoseConfig,
    flipped: list[np.ndarray] | None = None,
) -> np.ndarray:
    """Model outputs for ``B`` crops (and for their flips) -> ``(B, K, 3)`` in image pixels.

    Flipped outputs are mirrored back with the card's flip pairs and averaged in.
    """
    k = outputs[0].shape[1]
    if k != layout.n_keypoints:
        raise PoseModelError(
            f"{card.name} returned {k} keypoints but its card's layout {layout.name} has "
            f"{layout.n_keypoints}; register it again with the right --layout"
        )
    width = card.input_size[0]
    perm = flip_indices(card.flip_pairs, k)
    if card.output == "heatmap":
        heatmaps = outputs[0]
        if flipped is not None:
            back = flip_back_heatmaps(flipped[0], perm, width)
            heatmaps = 0.5 * (heatmaps + back)
        kp = decode_heatmaps(heatmaps, card.input_size, config.refine, config.dark_kernel)
    else:
        sx, sy = outputs[0], outputs[1]
        if flipped is not None:
            fx, fy = flip_back_simcc(flipped[0], flipped[1], perm, width)
            sx, sy = 0.5 * (sx + fx), 0.5 * (sy + fy)
        kp = decode_simcc(sx, sy, card.simcc_split_ratio or 2.0)
    kp[..., :2] = apply_affine(invert_affine(mats), kp[..., :2])
    missing = ~(kp[..., 2] > config.keypoint_threshold)
    kp[missing] = (np.nan, np.nan, 0.0)
    return kp


def _chunks(frames: Iterable[np.ndarray], size: int) -> Iterator[list[np.ndarray]]:
    it = iter(frames)
    while chunk := list(islice(it, size)):
        yield chunk


class TopDownPoseEstimator:
    """:class:`~pipeline.pose.result.PoseEstimator` over a registered ONNX pose model.

    With a detector, people are detected in every frame and the subject is followed with
    :func:`~pipeline.pose.tracking.track_step` (largest first, then continuity); without
    one, each frame's box is the full frame (or the previous frame's keypoints). A
    BlazePose card runs :class:`~pipeline.pose.blazepose.BlazePoseEstimator` (its own
    detector, torso-rotated crops tracked from frame to frame).
    """

    def __init__(
        self,
        card: PoseModelCard,
        config: PoseConfig = PoseConfig(),
        detector: DetectorCard | None = None,
    ) -> None:
        if config.batch_size < 1:
            raise PoseError(f"batch_size must be at least 1, got {config.batch_size}")
        if config.refine not in ("dark", "quadratic", "none"):
            raise PoseError(f"refine {config.refine!r} must be 'dark', 'quadratic' or 'none'")
        if config.dark_kernel < 3 or config.dark_kernel % 2 == 0:
            raise PoseError(f"dark_kernel must be an odd size >= 3, got {config.dark_kernel}")
        if config.box_padding <= 0:
            raise PoseError(f"box_padding must be > 0, got {config.box_padding}")
        self.card = card
        self.config = config
        self.layout = get_layout(card.layout)
        self.blazepose = (
            BlazePoseEstimator(
                card,
                replace(
                    config.blazepose,
                    keypoint_threshold=config.keypoint_threshold,
                    intra_op_threads=config.intra_op_threads,
                    tracking=config.tracking,
                ),
                detector,
            )
            if card.output == "blazepose"
            else None
        )
        self.detector = (
            PersonDetector(detector, config.intra_op_threads, config.batch_size)
            if detector is not None and self.blazepose is None
            else None
        )
        self._session: ort.InferenceSession | None = None

    def session(self) -> ort.InferenceSession:
        """The model's session, loaded (and checked against the card) on first use."""
        if self.blazepose is not None:
            return self.blazepose.session_of(self.card)
        if self._session is None:
            session = verified_session(
                self.card.model_path(), self.card.sha256, self.config.intra_op_threads
            )
            card = self.card
            check_pose_signature(
                session, self.layout, card.input_size, card.output, card.simcc_split_ratio
            )
            self._session = session
        return self._session

    def infer(self, x: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
        """``(B, 3, h, w)`` inputs -> the model's outputs, and its outputs on the flipped inputs."""
        if not self.config.flip_test:
            return run_batched(self.session(), x, self.config.batch_size), None
        both = run_batched(
            self.session(), np.concatenate([x, x[..., ::-1]]), self.config.batch_size
        )
        n = x.shape[0]
        return [o[:n] for o in both], [o[n:] for o in both]

    def _boxes(
        self, frames: list[np.ndarray], state: TrackState, previous: np.ndarray | None
    ) -> tuple[np.ndarray, TrackState]:
        full = np.array([[0.0, 0.0, f.shape[1], f.shape[0]] for f in frames])
        if self.detector is None:
            if self.config.follow_keypoints and previous is not None:
                box = boxes_from_keypoints(
                    previous[None], self.config.tracking.min_keypoint_confidence
                )
                if np.isfinite(box).all() and box_area(box)[0] > 0:
                    return box, state
            return full, state
        boxes = np.full((len(frames), 4), np.nan)
        for i, dets in enumerate(self.detector.detect(frames)):
            idx, state = track_step(state, dets[:, :4], self.config.tracking)
            if idx >= 0:
                boxes[i] = dets[idx, :4]
            elif state.box is not None and state.lost <= self.config.coast_frames:
                boxes[i] = state.box
        return boxes, state

    def estimate(self, frames: Iterable[np.ndarray]) -> PoseResult:
        """``(H, W, 3)`` BGR uint8 frames -> :class:`PoseResult` of ``(T, K, 3)`` keypoints."""
        if self.blazepose is not None:
            return self.blazepose.estimate(frames)
        size = (
            1 if self.config.follow_keypoints and self.detector is None else self.config.batch_size
        )
        state, previous, n_seen = TrackState(), None, 0
        all_kp, all_boxes = [], []
        for chunk in _chunks(frames, size):
            chunk = [check_frame(f, n_seen + i) for i, f in enumerate(chunk)]
            n_seen += len(chunk)
            boxes, state = self._boxes(chunk, state, previous)
            kp = np.full((len(chunk), self.layout.n_keypoints, 3), np.nan)
            kp[..., 2] = 0.0
            ok = np.flatnonzero(np.isfinite(boxes).all(axis=1))
            if ok.size:
                x, mats = preprocess_pose(
                    [chunk[i] for i in ok], boxes[ok], self.card, self.config.box_padding
                )
                outputs, flipped = self.infer(x)
                kp[ok] = postprocess_pose(
                    outputs, mats, self.card, self.layout, self.config, flipped
                )
            previous = kp[-1]
            all_kp.append(kp)
            all_boxes.append(boxes)
        k = self.layout.n_keypoints
        return PoseResult(
            keypoints=np.concatenate(all_kp) if all_kp else np.zeros((0, k, 3)),
            layout=self.layout,
            source=f"{self.card.name}@{self.card.version}",
            boxes=np.concatenate(all_boxes) if all_boxes else np.zeros((0, 4)),
        )
