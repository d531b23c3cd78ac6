"""How much the ONNX pose step costs beyond bare inference (pre- and post-processing).

Times :class:`~pipeline.pose.topdown.TopDownPoseEstimator` on synthetic frames against
onnxruntime's ``session.run`` alone on the same input batches, and reports per-frame
milliseconds and their ratio. ``--tiny`` builds the synthetic test model as a demo when
no model is registered::

    python -m benchmarks.pose_overhead --model NAME [--frames 64] [--batch-size 8]
    python -m benchmarks.pose_overhead --tiny [--tiny-output simcc]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np

from pipeline.errors import PoseModelError
from pipeline.pose.cards import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    PoseModelCard,
    add_pose_model,
    get_pose_model,
)
from pipeline.pose.layouts import get_layout
from pipeline.pose.topdown import PoseConfig, TopDownPoseEstimator, preprocess_pose
from pipeline.synthetic import pose_scenes as synthetic


def synthetic_frames(
    card: PoseModelCard, n_frames: int, frame_size: tuple[int, int]
) -> list[np.ndarray]:
    """``n_frames`` disk scenes of the card's layout at ``frame_size`` (w, h)."""
    layout = get_layout(card.layout)
    rng = np.random.default_rng(0)
    w, h = frame_size
    box = (0.1 * w, 0.05 * h, 0.9 * w, 0.95 * h)
    radius = max(2.0, 0.3 * h / (int(synthetic.color_groups(layout).max()) + 1))
    return [
        synthetic.render_scene(layout, box, frame_size, rng, radius)[0] for _ in range(n_frames)
    ]


def _seconds(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _best_of(repeats: int, *fns: Callable[[], object]) -> list[float]:
    """Fastest of ``repeats`` runs of each, interleaved so that load drift hits both alike."""
    times = [[_seconds(fn) for fn in fns] for _ in range(repeats)]
    return [min(col) for col in zip(*times, strict=True)]


def run(
    model: str | PoseModelCard,
    n_frames: int = 64,
    batch_size: int = 8,
    frame_size: tuple[int, int] = (640, 480),
    repeats: int = 5,
    threads: int = 1,
    flip_test: bool = False,
) -> dict[str, Any]:
    """Per-frame ms of the full pose step and of bare ``session.run``, and their ratio."""
    card = model if isinstance(model, PoseModelCard) else get_pose_model(model)
    if card.output == "blazepose":  # frame-by-frame tracking: its own reference
        from benchmarks.blazepose_overhead import run as run_blazepose

        return run_blazepose(card, n_frames, repeats=min(repeats, 3), threads=threads)
    config = PoseConfig(batch_size=batch_size, intra_op_threads=threads, flip_test=flip_test)
    estimator = TopDownPoseEstimator(card, config)
    frames = synthetic_frames(card, n_frames, frame_size)
    session = estimator.session()
    boxes = np.array([[0.0, 0.0, f.shape[1], f.shape[0]] for f in frames])
    x, _ = preprocess_pose(frames, boxes, card)
    if flip_test:
        x = np.concatenate([x, x[..., ::-1]])
    fixed = session.get_inputs()[0].shape[0]
    step = fixed if isinstance(fixed, int) and fixed > 0 else batch_size
    batches = [x[i : i + step] for i in range(0, len(x), step)]
    name = session.get_inputs()[0].name
    estimator.estimate(frames[:batch_size])  # warm up
    full, bare = _best_of(
        repeats,
        lambda: estimator.estimate(frames),
        lambda: [session.run(None, {name: b}) for b in batches],
    )
    return {
        "model": f"{card.name}@{card.version}",
        "output": card.output,
        "input_size": list(card.input_size),
        "frame_size": list(frame_size),
        "n_frames": n_frames,
        "batch_size": batch_size,
        "threads": threads,
        "flip_test": flip_test,
        "providers": session.get_providers(),
        **per_frame_ms(full, bare, n_frames),
    }


def per_frame_ms(full: float, bare: float, n_frames: int) -> dict[str, float]:
    """Whole estimator vs bare inference, per frame: both, what pre/post adds, and the ratio."""
    return {
        "full_ms_per_frame": 1000 * full / n_frames,
        "inference_ms_per_frame": 1000 * bare / n_frames,
        "pre_post_ms_per_frame": 1000 * (full - bare) / n_frames,
        "overhead_ratio": full / bare,
    }


@contextmanager
def tiny_model(
    output: Literal["heatmap", "simcc"] = "heatmap", layout_name: str = "coco-17"
) -> Iterator[PoseModelCard]:
    """Register the synthetic test model in a temporary models folder for the duration."""
    previous = os.environ.get("MARKERFLOW_MODELS_DIR")
    with tempfile.TemporaryDirectory(prefix="markerflow-pose-") as tmp:
        os.environ["MARKERFLOW_MODELS_DIR"] = str(Path(tmp) / "assets")
        try:
            layout = get_layout(layout_name)
            path = Path(tmp) / "tiny.onnx"
            build = (
                synthetic.build_heatmap_model
                if output == "heatmap"
                else synthetic.build_simcc_model
            )
            build(path, layout, (192, 256), IMAGENET_MEAN, IMAGENET_STD)
            yield add_pose_model(path, layout.name, f"tiny-{output}", license="Apache-2.0")
        finally:
            if previous is None:
                os.environ.pop("MARKERFLOW_MODELS_DIR", None)
            else:
                os.environ["MARKERFLOW_MODELS_DIR"] = previous


def _report(result: dict[str, Any]) -> str:
    return (
        f"{result['model']} ({result['output']}, input {result['input_size'][0]}x"
        f"{result['input_size'][1]}, batch {result['batch_size']}, {result['n_frames']} frames "
        f"of {result['frame_size'][0]}x{result['frame_size'][1]}, "
        f"{','.join(result['providers'])}): "
        f"full {result['full_ms_per_frame']:.2f} ms/frame, bare session.run "
        f"{result['inference_ms_per_frame']:.2f} ms/frame, pre+post "
        f"{result['pre_post_ms_per_frame']:.2f} ms/frame; overhead ratio "
        f"{result['overhead_ratio']:.2f}x"
    )


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="registered pose model name (default: the only one)")
    parser.add_argument("--tiny", action="store_true", help="use the synthetic test model")
    parser.add_argument("--tiny-output", choices=("heatmap", "simcc"), default="heatmap")
    parser.add_argument("--tiny-layout", default="coco-17", help="keypoint layout of --tiny")
    parser.add_argument("--frames", type=int, default=64)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--flip-test", action="store_true")
    parser.add_argument("--json", type=Path, help="also write the result here")
    args = parser.parse_args(argv)
    kwargs = {
        "n_frames": args.frames,
        "batch_size": args.batch_size,
        "threads": args.threads,
        "flip_test": args.flip_test,
    }
    if args.tiny:
        with tiny_model(args.tiny_output, args.tiny_layout) as card:
            result = run(card, **kwargs)
    else:
        try:
            card = get_pose_model(args.model)
        except PoseModelError as exc:
            raise PoseModelError(f"{exc}; or try the synthetic demo model with --tiny") from exc
        result = run(card, **kwargs)
    print(_report(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
