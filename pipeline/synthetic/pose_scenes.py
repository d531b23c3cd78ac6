"""Synthetic pose scenes and tiny ONNX pose/detector models, for tests and demos.

A scene is one coloured disk per keypoint; mirror partners (``LWrist``/``RWrist``) share
a colour and the subject faces the camera, so right-side keypoints lie in the left half
of the box. The tiny models have HRNet's and RTMPose's signatures and "see" the disks:
per keypoint, how close each pixel's colour is to the keypoint's colour (1x1 convolutions,
square, sum, Exp), restricted to the keypoint's half of the crop (which makes them
flip-symmetric), then pooled into heatmaps (stride 4) or max-projected onto rows and
columns and upsampled into SimCC vectors. Building a model needs the ``onnx`` package
(a dev dependency).
"""

from __future__ import annotations

import colorsys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pipeline.errors import PoseError
from pipeline.pose.layouts import Layout

OPSET = 17
#: Blur (input pixels) of the SimCC model's colour match: a disk's projection must peak.
BLUR_SIGMA = 3.0
BACKGROUND_BGR = (40, 40, 40)


def color_groups(layout: Layout) -> np.ndarray:
    """``(K,)`` colour group of each keypoint: mirror partners share one."""
    group = np.full(layout.n_keypoints, -1)
    partner = layout.flip_indices()
    next_group = 0
    for k in range(layout.n_keypoints):
        if group[k] < 0:
            group[k] = group[partner[k]] = next_group
            next_group += 1
    return group


def group_colors(n_groups: int) -> np.ndarray:
    """``(G, 3)`` BGR uint8 fully saturated colours with evenly spaced hues."""
    rgb = [colorsys.hsv_to_rgb(g / n_groups, 1.0, 1.0) for g in range(n_groups)]
    return np.round(np.array(rgb)[:, ::-1] * 255).astype(np.uint8)


def sides(layout: Layout) -> np.ndarray:
    """``(K,)`` +1 for right-side keypoints (image left), -1 for left-side, 0 on the midline."""
    return np.array(
        [
            1
            if n[:1] == "R" and n[1:2].isupper()
            else -1
            if n[:1] == "L" and n[1:2].isupper()
            else 0
            for n in layout.names
        ]
    )


def scene_centers(
    layout: Layout, box: tuple[float, float, float, float], rng: np.random.Generator
) -> np.ndarray:
    """``(K, 2)`` disk centres inside ``box``: one row per mirror pair or midline point.

    Right-side points go left of the box centre, left-side points right of it, each at
    least 15% of the box width from the midline; positions get sub-pixel jitter.
    """
    x1, y1, x2, y2 = box
    cx, w, h = 0.5 * (x1 + x2), x2 - x1, y2 - y1
    groups, side = color_groups(layout), sides(layout)
    n_rows = int(groups.max()) + 1
    rows = y1 + h * (0.5 + np.arange(n_rows)) / n_rows
    offset = w * np.where(np.arange(n_rows) % 2, 0.3, 0.18)
    centers = np.stack([cx - side * offset[groups], rows[groups]], axis=1)
    return centers + rng.uniform(-0.2, 0.2, centers.shape) * min(w / 10, h / n_rows / 3)


def render_disks(
    centers: np.ndarray,
    colors: np.ndarray,
    frame_size: tuple[int, int],
    radius: float,
    frame: np.ndarray | None = None,
    supersample: int = 4,
) -> np.ndarray:
    """Anti-aliased disks at ``(K, 2)`` sub-pixel centres in ``(K, 3)`` BGR colours.

    Pixel ``(u, v)`` covers ``[u - 0.5, u + 0.5]``; returns an ``(h, w, 3)`` uint8 frame
    (drawn over ``frame`` if given, else over a dark background).
    """
    w, h = frame_size
    out = np.empty((h, w, 3), float)
    out[:] = BACKGROUND_BGR if frame is None else frame
    sub = (np.arange(supersample) + 0.5) / supersample - 0.5
    for (cx, cy), color in zip(centers, colors.astype(float), strict=True):
        u0, u1 = int(max(0, np.floor(cx - radius - 1))), int(min(w, np.ceil(cx + radius + 2)))
        v0, v1 = int(max(0, np.floor(cy - radius - 1))), int(min(h, np.ceil(cy + radius + 2)))
        us = (np.arange(u0, u1)[:, None] + sub).ravel()
        vs = (np.arange(v0, v1)[:, None] + sub).ravel()
        inside = ((us[None, :] - cx) ** 2 + (vs[:, None] - cy) ** 2) <= radius**2
        cover = inside.reshape(v1 - v0, supersample, u1 - u0, supersample).mean(axis=(1, 3))
        patch = out[v0:v1, u0:u1]
        out[v0:v1, u0:u1] = patch * (1 - cover[..., None]) + color * cover[..., None]
    return np.round(out).astype(np.uint8)


def render_scene(
    layout: Layout,
    box: tuple[float, float, float, float],
    frame_size: tuple[int, int],
    rng: np.random.Generator,
    radius: float = 8.0,
    frame: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One subject's disks in ``box`` -> ``(h, w, 3)`` BGR frame and ``(K, 2)`` true centres."""
    groups = color_groups(layout)
    centers = scene_centers(layout, box, rng)
    colors = group_colors(int(groups.max()) + 1)[groups]
    return render_disks(centers, colors, frame_size, radius, frame), centers


def _onnx() -> ModuleType:
    """The onnx module, imported only when a model is built."""
    try:
        import onnx
    except ImportError as exc:
        raise PoseError("building a synthetic ONNX model needs `pip install onnx`") from exc
    return onnx


def _color_match_nodes(
    onnx: ModuleType,
    layout: Layout,
    mean: tuple[float, float, float],
    std: tuple[float, float, float],
    temperature: float,
    zero_input: bool,
) -> tuple[list[Any], list[Any]]:
    """Nodes and initializers: input -> ``match`` (N, G, H, W), 1 where a pixel has colour g."""
    h = onnx.helper
    groups = color_groups(layout)
    n_groups = int(groups.max()) + 1
    rgb = group_colors(n_groups)[:, ::-1].astype(float)
    target = (rgb - np.asarray(mean)) / np.asarray(std)  # (G, 3) normalized colours
    pick = np.zeros((3 * n_groups, 3, 1, 1), np.float32)
    pick[np.arange(3 * n_groups), np.tile(np.arange(3), n_groups)] = 1.0
    inits = [
        onnx.numpy_helper.from_array(pick, "pick"),
        onnx.numpy_helper.from_array(-target.reshape(-1).astype(np.float32), "neg_target"),
        onnx.numpy_helper.from_array(np.ones((n_groups, 3, 1, 1), np.float32), "sum3"),
        onnx.numpy_helper.from_array(np.array(-1.0 / temperature, np.float32), "neg_inv_t"),
        onnx.numpy_helper.from_array(np.array(0.0 if zero_input else 1.0, np.float32), "gain"),
    ]
    nodes = [
        h.make_node("Mul", ["input", "gain"], ["seen"]),
        h.make_node("Conv", ["seen", "pick", "neg_target"], ["diff"]),
        h.make_node("Mul", ["diff", "diff"], ["sq"]),
        h.make_node("Conv", ["sq", "sum3"], ["dist"], group=n_groups),
        h.make_node("Mul", ["dist", "neg_inv_t"], ["logit"]),
        h.make_node("Exp", ["logit"], ["match"]),
    ]
    return nodes, inits


def _side_mask(layout: Layout, xs: np.ndarray, width: int, rows: int) -> np.ndarray:
    side = sides(layout)[:, None]
    half = np.where(xs[None, :] < width / 2, 1.0, -1.0)
    mask = ((side == 0) | (side == half)).astype(np.float32)  # (K, len(xs))
    return np.repeat(mask[None, :, None, :], rows, axis=2)


def build_heatmap_model(
    path: Path,
    layout: Layout,
    input_size: tuple[int, int],
    mean: tuple[float, float, float],
    std: tuple[float, float, float],
    stride: int = 4,
    temperature: float = 1.0,
    zero_input: bool = False,
    batch: int | str = "batch",
) -> Path:
    """HRNet-like ``N x 3 x H x W -> N x K x H/stride x W/stride`` model of a disk scene.

    Heatmap pixel ``j`` averages input pixels ``stride*j +- stride/2`` (mmpose's MSRA
    convention). ``zero_input`` makes the output ignore the image (a constant model);
    ``batch`` is the batch axis (a name: dynamic).
    """
    onnx = _onnx()
    h = onnx.helper
    w_in, h_in = input_size
    nodes, inits = _color_match_nodes(onnx, layout, mean, std, temperature, zero_input)
    hw, hh = w_in // stride, h_in // stride
    pad = stride // 2
    mask = _side_mask(layout, np.arange(hw) * stride, w_in, hh)
    inits += [
        onnx.numpy_helper.from_array(color_groups(layout).astype(np.int64), "groups"),
        onnx.numpy_helper.from_array(mask, "side_mask"),
    ]
    nodes += [
        h.make_node(
            "AveragePool",
            ["match"],
            ["pooled"],
            kernel_shape=[stride + 1, stride + 1],
            strides=[stride, stride],
            pads=[pad, pad, pad, pad],
        ),
        h.make_node("Gather", ["pooled", "groups"], ["per_kp"], axis=1),
        h.make_node("Mul", ["per_kp", "side_mask"], ["heatmaps"]),
    ]
    k = layout.n_keypoints
    return _save(
        onnx,
        path,
        nodes,
        inits,
        [("input", [3, h_in, w_in])],
        [("heatmaps", [k, hh, hw])],
        batch,
    )


def build_simcc_model(
    path: Path,
    layout: Layout,
    input_size: tuple[int, int],
    mean: tuple[float, float, float],
    std: tuple[float, float, float],
    split_ratio: float = 2.0,
    temperature: float = 1.0,
    zero_input: bool = False,
    batch: int | str = "batch",
) -> Path:
    """RTMPose-like ``N x 3 x H x W -> (N x K x W*r, N x K x H*r)`` model of a disk scene.

    The colour match is Gaussian-blurred, restricted to the keypoint's side, max-projected
    onto columns and rows and upsampled by ``r`` (cubic, so a peak can fall between
    pixels; bin ``i`` is pixel ``i / r``).
    """
    onnx = _onnx()
    h = onnx.helper
    w_in, h_in = input_size
    nodes, inits = _color_match_nodes(onnx, layout, mean, std, temperature, zero_input)
    n_groups = int(color_groups(layout).max()) + 1
    half = int(np.ceil(3 * BLUR_SIGMA))
    taps = np.exp(-0.5 * (np.arange(-half, half + 1) / BLUR_SIGMA) ** 2)
    taps = (taps / taps.sum()).astype(np.float32)
    inits += [
        onnx.numpy_helper.from_array(
            np.tile(taps[None, None, None], (n_groups, 1, 1, 1)), "blur_x"
        ),
        onnx.numpy_helper.from_array(
            np.tile(taps[None, None, :, None], (n_groups, 1, 1, 1)), "blur_y"
        ),
        onnx.numpy_helper.from_array(color_groups(layout).astype(np.int64), "groups"),
        onnx.numpy_helper.from_array(_side_mask(layout, np.arange(w_in), w_in, h_in), "side_mask"),
        onnx.numpy_helper.from_array(np.array([1, 1, 1, split_ratio], np.float32), "scales"),
        onnx.numpy_helper.from_array(np.array([2], np.int64), "axis2"),
    ]
    nodes += [
        h.make_node(
            "Conv", ["match", "blur_x"], ["smooth_x"], group=n_groups, pads=[0, half, 0, half]
        ),
        h.make_node(
            "Conv", ["smooth_x", "blur_y"], ["smooth"], group=n_groups, pads=[half, 0, half, 0]
        ),
        h.make_node("Gather", ["smooth", "groups"], ["per_kp"], axis=1),
        h.make_node("Mul", ["per_kp", "side_mask"], ["masked"]),
        h.make_node("ReduceMax", ["masked"], ["cols"], axes=[2], keepdims=1),
        h.make_node("ReduceMax", ["masked"], ["rows4"], axes=[3], keepdims=1),
        h.make_node("Transpose", ["rows4"], ["rows"], perm=[0, 1, 3, 2]),
    ]
    for src, dst in (("cols", "simcc_x"), ("rows", "simcc_y")):
        nodes += [
            h.make_node(
                "Resize",
                [src, "", "scales"],
                [f"{dst}_4d"],
                mode="cubic",
                coordinate_transformation_mode="asymmetric",
            ),
            h.make_node("Squeeze", [f"{dst}_4d", "axis2"], [dst]),
        ]
    k = layout.n_keypoints
    return _save(
        onnx,
        path,
        nodes,
        inits,
        [("input", [3, h_in, w_in])],
        [("simcc_x", [k, round(w_in * split_ratio)]), ("simcc_y", [k, round(h_in * split_ratio)])],
        batch,
    )


def build_detector_model(
    path: Path, input_size: tuple[int, int], dets: np.ndarray, labels: np.ndarray | None = None
) -> Path:
    """A ``1 x 3 x H x W -> dets 1 x M x 5 (+ labels 1 x M)`` model returning fixed ``(M, 5)``."""
    onnx = _onnx()
    h = onnx.helper
    w_in, h_in = input_size
    m = len(dets)
    inits = [
        onnx.numpy_helper.from_array(np.asarray(dets, np.float32)[None], "fixed"),
        onnx.numpy_helper.from_array(np.array(0.0, np.float32), "zero"),
        onnx.numpy_helper.from_array(
            np.zeros((1, m), np.int64) if labels is None else np.asarray(labels, np.int64)[None],
            "labels",
        ),
    ]
    nodes = [
        h.make_node("ReduceMean", ["input"], ["avg"], keepdims=0),
        h.make_node("Mul", ["avg", "zero"], ["nothing"]),
        h.make_node("Add", ["fixed", "nothing"], ["dets"]),
        h.make_node("Identity", ["labels"], ["labels_out"]),
    ]
    graph = h.make_graph(
        nodes,
        "tiny_detector",
        [h.make_tensor_value_info("input", onnx.TensorProto.FLOAT, [1, 3, h_in, w_in])],
        [
            h.make_tensor_value_info("dets", onnx.TensorProto.FLOAT, [1, m, 5]),
            h.make_tensor_value_info("labels_out", onnx.TensorProto.INT64, [1, m]),
        ],
        inits,
    )
    return _write(onnx, path, graph)


def _save(
    onnx: ModuleType,
    path: Path,
    nodes: list[Any],
    inits: list[Any],
    inputs: list[tuple[str, list[int]]],
    outputs: list[tuple[str, list[int]]],
    batch: int | str,
) -> Path:
    h = onnx.helper
    graph = h.make_graph(
        nodes,
        "tiny_pose",
        [h.make_tensor_value_info(n, onnx.TensorProto.FLOAT, [batch, *s]) for n, s in inputs],
        [h.make_tensor_value_info(n, onnx.TensorProto.FLOAT, [batch, *s]) for n, s in outputs],
        inits,
    )
    return _write(onnx, path, graph)


def _write(onnx: ModuleType, path: Path, graph: Any) -> Path:
    model = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", OPSET)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path
