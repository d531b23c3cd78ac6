"""BlazePose's two decodings on the same crops, scored by multi-view consistency.

Runs BlazePose over every camera of a calibrated recording (the real pose2sim demo by
default), keeps each frame's crop, and decodes the same model outputs twice: the regressed
coordinates, and MediaPipe's heatmap refinement. Each is triangulated with the given
calibration (no view dropped) and scored by its reprojection error: with all cameras, and
the mean over every camera pair. There is no ground truth on real video; agreement between
views is what a better 2D keypoint improves::

    python -m benchmarks.blazepose_decoding --calibration calibration.json \\
        --video cam01=cam01.mp4 --video cam02=cam02.mp4 ... [--json out.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.camera import Camera, load_cameras
from pipeline.pose.blazepose import BlazePoseConfig, BlazePoseEstimator, postprocess_landmarks
from pipeline.pose.blazepose_roi import preprocess_rois
from pipeline.pose.cards import get_pose_model
from pipeline.pose.layouts import to_markerflow
from pipeline.pose.onnx_sessions import run_batched
from pipeline.pose.tracking import TrackState
from pipeline.triangulation.dlt import triangulate
from pipeline.video import read_frames

DECODINGS = ("regression", "heatmap")


def decode_both(est: BlazePoseEstimator, frames: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
    """One camera -> ``{decoding: (T, 35, 3)}``; crops follow the default decoding's landmarks."""
    session = est.session_of(est.card)
    names = [o.name for o in session.get_outputs()]
    out: dict[str, list[np.ndarray]] = {d: [] for d in DECODINGS}
    roi, state = None, TrackState()
    for frame in frames:
        if roi is None:
            roi, state = est.detect(frame, state)
        if roi is None:
            for d in DECODINGS:
                out[d].append(np.full((est.layout.n_keypoints, 3), np.nan))
            continue
        x, to_image = preprocess_rois([frame], roi[None], 256, est.card.mean, est.card.std)
        raw = run_batched(session, x, 1)
        raw = [raw[names.index(n)] for n in ("landmarks", "presence", "heatmap")]
        for d in DECODINGS:
            kp, next_roi, _ = postprocess_landmarks(
                raw, to_image, 256, replace(est.config, decoding=d)
            )
            out[d].append(kp[0])
            if d == est.config.decoding:
                roi = next_roi[0]
    return {d: np.array(v) for d, v in out.items()}


def score(keypoints: list[np.ndarray], cameras: list[Camera]) -> dict[str, float]:
    """``C`` cameras' ``(T, 20, 3)`` -> median reprojection px with all, mean over pairs."""
    kp = np.stack(keypoints)
    every = triangulate(kp[..., :2], kp[..., 2], cameras, 0.2, None).reprojection_error_px
    pairs = [
        np.nanmedian(
            triangulate(
                kp[[a, b]][..., :2], kp[[a, b]][..., 2], [cameras[a], cameras[b]], 0.2, None
            ).reprojection_error_px
        )
        for a, b in itertools.combinations(range(len(cameras)), 2)
    ]
    return {
        "all_cameras_median_px": float(np.nanmedian(every)),
        "pairs_mean_median_px": float(np.mean(pairs)),
    }


def run(calibration: Path, videos: dict[str, Path]) -> dict[str, Any]:
    cameras = [c for c in load_cameras(calibration) if c.name in videos]
    est = BlazePoseEstimator(get_pose_model("blazepose-full"), BlazePoseConfig())
    per_camera = [decode_both(est, list(read_frames(videos[c.name]))) for c in cameras]
    result = {}
    for d in DECODINGS:
        result[d] = score([to_markerflow(p[d], est.layout) for p in per_camera], cameras)
    return {"cameras": [c.name for c in cameras], "default": est.config.decoding, **result}


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibration", type=Path, required=True)
    parser.add_argument("--video", action="append", required=True, help="CAMERA=PATH")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    videos = dict(v.split("=", 1) for v in args.video)
    result = run(args.calibration, {k: Path(v) for k, v in videos.items()})
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
