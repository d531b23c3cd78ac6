"""Pre/post overhead of the BlazePose estimator against bare onnxruntime, at its real size.

The estimator runs one frame at a time (each crop follows the previous frame's landmarks),
so the bare reference is the same: ``session.run`` of the landmark model on each frame's
``(1, 3, 256, 256)`` crop, plus the detector on the first frame. Frames are the real demo
recording's (1080x1920) where it is installed, else synthetic scenes of that size.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.pose_overhead import per_frame_ms
from models.registry import assets_root
from pipeline.pose.blazepose import BlazePoseConfig, BlazePoseEstimator
from pipeline.pose.blazepose_roi import frame_rois, preprocess_rois
from pipeline.pose.cards import PoseModelCard
from pipeline.pose.tracking import TrackState
from pipeline.video import read_frames

DEMO = ("pose2sim-demo-single", "0.10.49", "videos", "cam01.mp4")


def demo_or_synthetic_frames(n_frames: int) -> tuple[list[np.ndarray], str]:
    """``n_frames`` of the demo's cam01 (looped if short), or noise frames of its size."""
    path = assets_root().joinpath(*DEMO)
    if path.is_file():
        frames = []
        for frame in read_frames(path):
            frames.append(frame)
            if len(frames) == n_frames:
                break
        while len(frames) < n_frames:
            frames += frames[: n_frames - len(frames)]
        return frames, f"real: {path.name} of pose2sim's Demo_SinglePerson"
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (1920, 1080, 3), np.uint8) for _ in range(n_frames)], (
        "synthetic noise, 1080x1920 (the demo sample is not installed)"
    )


def _seconds(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def run(
    card: PoseModelCard, n_frames: int = 64, repeats: int = 3, threads: int = 1
) -> dict[str, Any]:
    """Per-frame ms of the BlazePose step and of bare ``session.run`` on the same inputs."""
    est = BlazePoseEstimator(card, BlazePoseConfig(intra_op_threads=threads))
    frames, what = demo_or_synthetic_frames(n_frames)
    pose, det = est.session_of(est.card), est.session_of(est.detector)
    # The inputs the estimator feeds its models: the detector's letterbox, then each crop.
    det_x, _ = preprocess_rois(
        frames[:1], frame_rois([frames[0].shape[1::-1]]), 224, est.detector.mean, est.detector.std
    )
    rois, roi = [], est.detect(frames[0], TrackState())[0]
    for frame in frames:
        if roi is None:
            roi = frame_rois([frame.shape[1::-1]])[0]
        rois.append(roi)
        roi = est.landmarks([frame], roi[None])[1][0]
    crops = [
        preprocess_rois([f], r[None], 256, card.mean, card.std)[0]
        for f, r in zip(frames, rois, strict=True)
    ]
    pose_in, det_in = pose.get_inputs()[0].name, det.get_inputs()[0].name

    def bare() -> None:
        det.run(None, {det_in: det_x})
        for x in crops:
            pose.run(None, {pose_in: x})

    est.estimate(frames[:2])  # warm up
    times = [(_seconds(lambda: est.estimate(frames)), _seconds(bare)) for _ in range(repeats)]
    full, raw = min(t[0] for t in times), min(t[1] for t in times)
    return {
        "model": f"{card.name}@{card.version}",
        "output": card.output,
        "input_size": list(card.input_size),
        "frames": what,
        "frame_size": list(frames[0].shape[1::-1]),
        "n_frames": n_frames,
        "batch_size": 1,
        "threads": threads,
        "flip_test": False,
        "providers": pose.get_providers(),
        **per_frame_ms(full, raw, n_frames),
    }
