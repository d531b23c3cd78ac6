"""Check an ONNX pose or person-detector model's inputs and outputs against what is declared.

Pose (top-down): one ``N x 3 x H x W`` input; either HRNet-style heatmaps ``N x K x h x w``
or RTMPose-style SimCC vectors ``N x K x (W*r)`` and ``N x K x (H*r)``. Dimensions the
model leaves dynamic are taken from the declaration; static ones must agree with it.
"""

from __future__ import annotations

from typing import Literal

import onnxruntime as ort

from pipeline.errors import PoseModelError
from pipeline.pose.layouts import Layout
from pipeline.pose.onnx_sessions import signature

DEFAULT_SIMCC_SPLIT_RATIO = 2.0


def _static(dim: object) -> int | None:
    return dim if isinstance(dim, int) and dim > 0 else None


def _image_input(
    session: ort.InferenceSession, declared: tuple[int, int] | None
) -> tuple[int, int]:
    inputs = session.get_inputs()
    shape = inputs[0].shape if len(inputs) == 1 else []
    if len(shape) != 4 or _static(shape[1]) not in (3, None):
        raise PoseModelError(
            f"the model must take one N x 3 x H x W image input; it has {signature(session)}"
        )
    h, w = _static(shape[2]), _static(shape[3])
    if declared is not None:
        if (w is not None and w != declared[0]) or (h is not None and h != declared[1]):
            raise PoseModelError(
                f"--input-size {declared[0]}x{declared[1]} (WxH) disagrees with the model's "
                f"input {list(shape)} (N, 3, H, W); use --input-size {w}x{h} or omit it"
            )
        return declared
    if h is None or w is None:
        raise PoseModelError(
            f"the model's input size is dynamic ({list(shape)}); pass --input-size WxH"
        )
    return w, h


def check_pose_signature(
    session: ort.InferenceSession,
    layout: Layout,
    input_size: tuple[int, int] | None,
    output: Literal["heatmap", "simcc"] | None,
    simcc_split_ratio: float | None,
) -> tuple[tuple[int, int], Literal["heatmap", "simcc"], float | None]:
    """-> the resolved (w, h) input size, output type, and SimCC split ratio (None for heatmaps)."""
    if output not in (None, "heatmap", "simcc"):
        raise PoseModelError(f"output type {output!r} must be 'heatmap' or 'simcc'")
    w, h = _image_input(session, input_size)
    outs = session.get_outputs()
    ranks = [len(o.shape) for o in outs]
    found: Literal["heatmap", "simcc"] | None = None
    if ranks[:1] == [4]:
        found = "heatmap"
    elif ranks[:2] == [3, 3]:
        found = "simcc"
    if found is None:
        raise PoseModelError(
            "the model's outputs are neither heatmaps (N x K x h x w) nor SimCC vectors "
            f"(N x K x W*r, N x K x H*r): {signature(session)}"
        )
    if output is not None and output != found:
        raise PoseModelError(
            f"the card says --output {output} but the model gives {found} outputs "
            f"({signature(session)}); use --output {found}"
        )
    n_out = 1 if found == "heatmap" else 2
    for o in outs[:n_out]:
        k = _static(o.shape[1])
        if k is not None and k != layout.n_keypoints:
            raise PoseModelError(
                f"output {o.name} has {k} keypoints but layout {layout.name} has "
                f"{layout.n_keypoints}; pass the layout the model was trained on"
            )
    if found == "heatmap":
        return (w, h), found, None
    lx, ly = _static(outs[0].shape[2]), _static(outs[1].shape[2])
    if lx is None or ly is None:
        return (w, h), found, simcc_split_ratio or DEFAULT_SIMCC_SPLIT_RATIO
    rx, ry = lx / w, ly / h
    if abs(rx - ry) > 1e-6:
        raise PoseModelError(
            f"SimCC lengths {lx} and {ly} are not one split ratio times the input {w}x{h} (WxH); "
            "check --input-size"
        )
    if simcc_split_ratio is not None and abs(simcc_split_ratio - rx) > 1e-6:
        raise PoseModelError(
            f"SimCC split ratio {simcc_split_ratio} disagrees with the model's {rx:g} "
            f"({lx} bins over {w} px); omit it"
        )
    return (w, h), found, rx


def check_detector_signature(
    session: ort.InferenceSession, input_size: tuple[int, int] | None
) -> tuple[tuple[int, int], Literal["dets", "boxes-scores"]]:
    """-> the resolved (w, h) input size and the output format (``dets`` or ``boxes-scores``)."""
    size = _image_input(session, input_size)
    shapes = [list(o.shape) for o in session.get_outputs()]
    if shapes and len(shapes[0]) == 3 and shapes[0][2] == 5:
        if len(shapes) > 1 and len(shapes[1]) != 2:
            raise PoseModelError(
                f"a dets (N x M x 5) detector's second output must be N x M labels: "
                f"{signature(session)}"
            )
        return size, "dets"
    if len(shapes) >= 2 and len(shapes[0]) == 3 and shapes[0][2] == 4 and len(shapes[1]) == 2:
        return size, "boxes-scores"
    raise PoseModelError(
        "a person detector must output dets N x M x 5 (x1, y1, x2, y2, score) [+ labels N x M] "
        f"or boxes N x M x 4 and scores N x M; this one has {signature(session)}"
    )
