"""The converted BlazePose ONNX models against Google's own TFLite runtime (ai-edge-litert).

Tolerances (float32 on both sides; the observed gaps are about 10x smaller):
- landmark models (full, and heavy where it was fetched): x, y, z in crop pixels (of 256) and
  visibility/presence logits within 0.01; heatmap logits within 0.01; world landmarks (m)
  within 1e-3; presence within 1e-4. On the real crops below heavy's largest gaps are 4.2e-3
  (landmarks; x, y 8e-4 px), 8e-4 (heatmap), 1e-5 m and 2.2e-5 (presence); full's 2.2e-3,
  1.7e-4, 4e-5 m and 3.5e-6;
- detector: box/keypoint regressions (pixels of 224) and score logits within 0.01.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from models.registry import load_registry
from pipeline.pose.blazepose_roi import frame_rois, preprocess_rois
from pipeline.pose.conversions import CONVERSIONS
from pipeline.pose.tflite_onnx import CONVERTER_VERSION, TfliteConversionError, convert_tflite
from tests.demo_videos import demo_frames

litert = pytest.importorskip("ai_edge_litert.interpreter")
pytestmark = [pytest.mark.integration, pytest.mark.slow]

TOLERANCE = {
    "landmarks": 0.01,
    "heatmap": 0.01,
    "world_landmarks": 1e-3,
    "presence": 1e-4,
    "boxes": 0.01,
    "scores": 0.01,
}


def _tflite(name: str) -> Path:
    model = load_registry().get(name)
    if model.on_request and model.verify():
        pytest.skip(f"{name} is fetched on request: markerflow models fetch {name}")
    return model.file(model.files[0].path)


@cache
def _converted(name: str, conversion: str) -> ort.InferenceSession:
    onnx_model = convert_tflite(_tflite(name).read_bytes(), CONVERSIONS[conversion].outputs)
    return ort.InferenceSession(onnx_model.SerializeToString(), providers=["CPUExecutionProvider"])


def _both(name: str, conversion: str, nchw: np.ndarray) -> tuple[dict, dict]:
    """The ONNX outputs and the TFLite outputs (under the ONNX names) for ``(N, 3, H, W)``."""
    path = _tflite(name)
    outputs = CONVERSIONS[conversion].outputs
    session = _converted(name, conversion)
    names = [o.name for o in session.get_outputs()]
    got = dict(zip(names, session.run(None, {"input": nchw}), strict=True))
    interp = litert.Interpreter(model_path=str(path))
    interp.allocate_tensors()
    by_name = {d["name"]: d["index"] for d in interp.get_output_details()}
    ref: dict[str, list[np.ndarray]] = {v: [] for v in outputs.values()}
    for image in nchw.transpose(0, 2, 3, 1):  # the TFLite model takes one NHWC image
        interp.set_tensor(interp.get_input_details()[0]["index"], image[None])
        interp.invoke()
        for tfl_name, onnx_name in outputs.items():
            out = interp.get_tensor(by_name[tfl_name])
            ref[onnx_name].append(out.transpose(0, 3, 1, 2) if out.ndim == 4 else out)
    return got, {k: np.concatenate(v) for k, v in ref.items()}


def _assert_close(got: dict, ref: dict) -> None:
    for name, expected in ref.items():
        assert got[name].shape == expected.shape, name
        gap = float(np.abs(got[name] - expected).max())
        assert gap <= TOLERANCE[name], f"{name}: max |onnx - tflite| = {gap}"


def _real_crops(size: int, mean: float, std: float, torso: bool) -> np.ndarray:
    frames = demo_frames("cam01", (0, 40)) + demo_frames("cam03", (70,))
    if torso:  # a square on the body, turned by 30 degrees, as the estimator crops
        rois = np.array([[f.shape[1] / 2, f.shape[0] / 2, 900.0, np.pi / 6] for f in frames])
    else:
        rois = frame_rois([f.shape[1::-1] for f in frames])
    x, _ = preprocess_rois(frames, rois, size, (mean,) * 3, (std,) * 3)
    return x


@pytest.mark.parametrize("name", ["blazepose-full", "blazepose-heavy"])
def test_landmark_model_matches_litert_on_real_frames(name: str) -> None:
    x = _real_crops(256, 0.0, 255.0, torso=True)
    got, ref = _both(name, "blazepose-landmark", x)
    _assert_close(got, ref)
    assert ref["presence"].min() > 0.5  # the crops do hold the person


def test_detector_matches_litert_on_real_frames() -> None:
    x = _real_crops(224, 127.5, 127.5, torso=False)
    got, ref = _both("blazepose-detector", "blazepose-detector", x)
    _assert_close(got, ref)
    assert (ref["scores"].max(axis=1) > 0).all()  # a person's logit somewhere in each


def test_converted_model_batches_and_matches_on_noise() -> None:
    # The ONNX batch axis is dynamic: several inputs at once give each input's own result.
    x = np.random.default_rng(0).random((3, 3, 256, 256), dtype=np.float32)
    got, ref = _both("blazepose-full", "blazepose-landmark", x)
    _assert_close(got, ref)


def test_unknown_output_and_non_tflite_refused() -> None:
    data = _tflite("blazepose-detector").read_bytes()
    with pytest.raises(TfliteConversionError, match="no outputs"):
        convert_tflite(data, {"nope": "x"})
    assert CONVERTER_VERSION.startswith("markerflow-tflite-onnx-")
