"""A small TFLite -> ONNX converter: exactly the ops of MediaPipe's BlazePose models.

``tflite2onnx`` fails on these models and ``tf2onnx`` needs TensorFlow, so this reads the
TFLite flatbuffer (the ``tflite`` package) and writes ONNX (the ``onnx`` package) itself.

- Constants are folded at conversion: float16 weights (``DEQUANTIZE``) become float32 and
  sparse ones (``DENSIFY``, CSR without block maps) dense.
- Every 4-D activation is kept NCHW, so the ONNX model takes ``(N, 3, H, W)`` input like
  markerflow's other pose models; weights are transposed to match, and a tensor leaving 4-D
  (``RESHAPE``) is put back in TFLite's NHWC order first. The batch axis is dynamic.
- Only the graph that feeds the requested outputs is emitted. A 4-D output is NCHW.

Ops: ADD, CONCATENATION, CONV_2D, DEPTHWISE_CONV_2D, DEPTH_TO_SPACE, LOGISTIC, MAX_POOL_2D,
PAD, RESHAPE, RESIZE_BILINEAR (plus the folded DEQUANTIZE and DENSIFY), with fused RELU or
RELU6. Anything else is refused with :class:`TfliteConversionError`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from pipeline.errors import ModelAssetError
from pipeline.pose.tflite_sparse import densify

#: Bump on any change of the ONNX it writes; recorded in every converted model's card.
CONVERTER_VERSION: Final = "markerflow-tflite-onnx-1"
OPSET: Final = 17
_NCHW_TO_NHWC: Final = (0, 2, 3, 1)
_NHWC_TO_NCHW: Final = (0, 3, 1, 2)
_NUMPY_TYPES: Final = {0: np.float32, 1: np.float16, 2: np.int32, 3: np.uint8, 4: np.int64}
_SAME, _VALID = 0, 1


class TfliteConversionError(ModelAssetError):
    """A TFLite model uses an op or a form this converter does not handle."""


def _tflite() -> Any:
    try:
        import tflite
    except ImportError as exc:
        raise TfliteConversionError(
            "converting a TFLite model needs the `tflite` package (pip install tflite==2.18.0)"
        ) from exc
    return tflite


def _onnx() -> Any:
    try:
        import onnx
    except ImportError as exc:
        raise TfliteConversionError(
            "converting a TFLite model needs the `onnx` package (pip install onnx==1.23.2)"
        ) from exc
    return onnx


@dataclass
class _Graph:
    """The ONNX graph being built, and what is known of each TFLite tensor."""

    nodes: list[Any] = field(default_factory=list)
    initializers: list[Any] = field(default_factory=list)
    consts: dict[int, np.ndarray] = field(default_factory=dict)
    #: Tensors whose ONNX value is NCHW (all 4-D activations).
    nchw: set[int] = field(default_factory=set)
    counter: int = 0

    def fresh(self, stem: str) -> str:
        self.counter += 1
        return f"{stem}_{self.counter}"

    def const(self, array: np.ndarray, stem: str = "const") -> str:
        name = self.fresh(stem)
        self.initializers.append(_onnx().numpy_helper.from_array(np.ascontiguousarray(array), name))
        return name

    def node(self, op: str, inputs: list[str], output: str | None = None, **attrs: Any) -> str:
        out = output or self.fresh(op.lower())
        self.nodes.append(_onnx().helper.make_node(op, inputs, [out], **attrs))
        return out


class _Converter:
    def __init__(self, data: bytes) -> None:
        tfl = _tflite()
        self.tfl = tfl
        self.model = tfl.Model.GetRootAsModel(data, 0)
        if self.model.SubgraphsLength() != 1:
            raise TfliteConversionError("only single-subgraph TFLite models are supported")
        self.sub = self.model.Subgraphs(0)
        self.op_names = {v: k for k, v in vars(tfl.BuiltinOperator).items() if k.isupper()}
        self.g = _Graph()

    # -- tensors -------------------------------------------------------------------------
    def shape(self, index: int) -> tuple[int, ...]:
        return tuple(int(d) for d in self.sub.Tensors(index).ShapeAsNumpy())

    def tensor_name(self, index: int) -> str:
        return f"t{index}"

    def _buffer(self, index: int) -> np.ndarray | None:
        tensor = self.sub.Tensors(index)
        raw = self.model.Buffers(tensor.Buffer()).DataAsNumpy()
        if isinstance(raw, int) or raw.size == 0:
            return None
        dtype = _NUMPY_TYPES.get(tensor.Type())
        if dtype is None:
            raise TfliteConversionError(f"tensor {tensor.Name()!r} has TFLite type {tensor.Type()}")
        values = np.frombuffer(raw.tobytes(), dtype=dtype)
        if tensor.Sparsity() is not None:
            return densify(values, self.shape(index), tensor.Sparsity())
        return values.reshape(self.shape(index))

    def constant(self, index: int) -> np.ndarray | None:
        if index not in self.g.consts:
            buf = self._buffer(index)
            if buf is None:
                return None
            self.g.consts[index] = buf
        return self.g.consts[index]

    def value(self, index: int) -> str:
        """The ONNX name of a TFLite tensor (constants become initializers on first use)."""
        const = self.constant(index)
        if const is None:
            return self.tensor_name(index)
        return self.g.const(const.astype(np.float32) if const.dtype == np.float16 else const)

    # -- walking the graph ---------------------------------------------------------------
    def op_name(self, op: Any) -> str:
        code = self.model.OperatorCodes(op.OpcodeIndex())
        return self.op_names.get(max(code.BuiltinCode(), code.DeprecatedBuiltinCode()), "?")

    def needed(self, outputs: set[int]) -> list[int]:
        """Operator indices feeding ``outputs``, in graph order."""
        producer = {}
        for i in range(self.sub.OperatorsLength()):
            for j in self.sub.Operators(i).OutputsAsNumpy():
                producer[int(j)] = i
        keep, stack = set(), list(outputs)
        while stack:
            t = stack.pop()
            if t in producer and producer[t] not in keep:
                keep.add(producer[t])
                stack += [int(j) for j in self.sub.Operators(producer[t]).InputsAsNumpy() if j >= 0]
        return sorted(keep)

    def options(self, op: Any, cls_name: str) -> Any:
        table = op.BuiltinOptions()
        opts = getattr(self.tfl, cls_name)()
        opts.Init(table.Bytes, table.Pos)
        return opts

    def activation(self, name: str, fused: int, output: str) -> None:
        if fused == 0:
            self.g.node("Identity", [name], output)
        elif fused == 1:
            self.g.node("Relu", [name], output)
        elif fused == 3:
            lo = self.g.const(np.array(0.0, np.float32))
            hi = self.g.const(np.array(6.0, np.float32))
            self.g.node("Clip", [name, lo, hi], output)
        else:
            raise TfliteConversionError(f"fused activation {fused} is not supported")

    def same_pads(self, size: tuple[int, int], kernel: tuple[int, int], stride: tuple[int, int],
                  dilation: tuple[int, int] = (1, 1)) -> list[int]:  # fmt: skip
        """TensorFlow's SAME padding as ONNX ``pads`` (top, left, bottom, right)."""
        before, after = [], []
        for n, k, s, d in zip(size, kernel, stride, dilation, strict=True):
            total = max((math.ceil(n / s) - 1) * s + (k - 1) * d + 1 - n, 0)
            before.append(total // 2)
            after.append(total - total // 2)
        return before + after

    # -- ops -----------------------------------------------------------------------------
    def convert_op(self, op: Any) -> None:
        kind = self.op_name(op)
        ins = [int(i) for i in op.InputsAsNumpy()]
        out = int(op.OutputsAsNumpy()[0])
        handler = getattr(self, f"op_{kind.lower()}", None)
        if handler is None:
            raise TfliteConversionError(f"TFLite op {kind} is not supported by this converter")
        handler(op, ins, out)

    def fold(self, ins: list[int], out: int) -> None:
        src = self.constant(ins[0])
        if src is None:
            raise TfliteConversionError("DEQUANTIZE/DENSIFY of a non-constant tensor")
        self.g.consts[out] = src.astype(np.float32) if src.dtype == np.float16 else src

    op_dequantize = op_densify = lambda self, _op, ins, out: self.fold(ins, out)  # noqa: E731

    def op_conv_2d(self, op: Any, ins: list[int], out: int, depthwise: bool = False) -> None:
        o = self.options(op, "DepthwiseConv2DOptions" if depthwise else "Conv2DOptions")
        weight = self.constant(ins[1])
        if weight is None:
            raise TfliteConversionError("convolution weights must be constant")
        weight = weight.astype(np.float32)
        _, h, w, c_in = self.shape(ins[0])
        kh, kw = weight.shape[1:3]
        stride, dilation = (o.StrideH(), o.StrideW()), (o.DilationHFactor(), o.DilationWFactor())
        if depthwise:  # [1, kh, kw, C*M] -> [C*M, 1, kh, kw], one group per input channel
            w_onnx, group = weight.transpose(3, 0, 1, 2), c_in
        else:  # [O, kh, kw, I] -> [O, I, kh, kw]
            w_onnx, group = weight.transpose(0, 3, 1, 2), 1
        pads = (
            self.same_pads((h, w), (kh, kw), stride, dilation)
            if o.Padding() == _SAME
            else [0, 0, 0, 0]
        )
        inputs = [self.value(ins[0]), self.g.const(w_onnx, "weight")]
        if len(ins) > 2 and ins[2] >= 0:
            inputs.append(self.value(ins[2]))
        y = self.g.node(
            "Conv",
            inputs,
            kernel_shape=[kh, kw],
            strides=list(stride),
            dilations=list(dilation),
            pads=pads,
            group=group,
        )
        self.activation(y, o.FusedActivationFunction(), self.tensor_name(out))
        self.g.nchw.add(out)

    def op_depthwise_conv_2d(self, op: Any, ins: list[int], out: int) -> None:
        self.op_conv_2d(op, ins, out, depthwise=True)

    def _operand(self, index: int, nchw: bool) -> str:
        const = self.constant(index)
        if const is None or not nchw:
            return self.value(index)
        const = const.astype(np.float32)
        full = const.reshape((1,) * (4 - const.ndim) + const.shape)
        return self.g.const(full.transpose(_NHWC_TO_NCHW))

    def op_add(self, op: Any, ins: list[int], out: int) -> None:
        nchw = any(i in self.g.nchw for i in ins)
        y = self.g.node("Add", [self._operand(i, nchw) for i in ins])
        self.activation(
            y, self.options(op, "AddOptions").FusedActivationFunction(), self.tensor_name(out)
        )
        if nchw:
            self.g.nchw.add(out)

    def op_pad(self, _op: Any, ins: list[int], out: int) -> None:
        pads = self.constant(ins[1])
        if pads is None or pads.shape != (4, 2):
            raise TfliteConversionError("PAD needs constant 4-D paddings")
        nchw = pads[list(_NHWC_TO_NCHW)]
        onnx_pads = self.g.const(np.concatenate([nchw[:, 0], nchw[:, 1]]).astype(np.int64))
        self.g.node("Pad", [self.value(ins[0]), onnx_pads], self.tensor_name(out))
        self.g.nchw.add(out)

    def op_max_pool_2d(self, op: Any, ins: list[int], out: int) -> None:
        o = self.options(op, "Pool2DOptions")
        _, h, w, _ = self.shape(ins[0])
        kernel, stride = (o.FilterHeight(), o.FilterWidth()), (o.StrideH(), o.StrideW())
        pads = self.same_pads((h, w), kernel, stride) if o.Padding() == _SAME else [0, 0, 0, 0]
        y = self.g.node(
            "MaxPool", [self.value(ins[0])], kernel_shape=list(kernel), strides=list(stride),
            pads=pads,
        )  # fmt: skip
        self.activation(y, o.FusedActivationFunction(), self.tensor_name(out))
        self.g.nchw.add(out)

    def op_resize_bilinear(self, op: Any, ins: list[int], out: int) -> None:
        o = self.options(op, "ResizeBilinearOptions")
        (_, h, w, _), (_, oh, ow, _) = self.shape(ins[0]), self.shape(out)
        mode = (
            "align_corners"
            if o.AlignCorners()
            else "half_pixel"
            if o.HalfPixelCenters()
            else "asymmetric"
        )
        scales = self.g.const(np.array([1.0, 1.0, oh / h, ow / w], np.float32))
        self.g.node(
            "Resize", [self.value(ins[0]), "", scales], self.tensor_name(out), mode="linear",
            coordinate_transformation_mode=mode,
        )  # fmt: skip
        self.g.nchw.add(out)

    def op_depth_to_space(self, op: Any, ins: list[int], out: int) -> None:
        size = self.options(op, "DepthToSpaceOptions").BlockSize()
        # TensorFlow's channel order (row, column, depth) is ONNX's DCR mode.
        self.g.node(
            "DepthToSpace", [self.value(ins[0])], self.tensor_name(out), blocksize=size, mode="DCR"
        )
        self.g.nchw.add(out)

    def op_logistic(self, _op: Any, ins: list[int], out: int) -> None:
        self.g.node("Sigmoid", [self.value(ins[0])], self.tensor_name(out))
        if ins[0] in self.g.nchw:
            self.g.nchw.add(out)

    def op_reshape(self, _op: Any, ins: list[int], out: int) -> None:
        x = self.value(ins[0])
        if ins[0] in self.g.nchw:  # reshape works on memory order: back to NHWC first
            x = self.g.node("Transpose", [x], perm=list(_NCHW_TO_NHWC))
        target = list(self.shape(out))
        if len(target) == 4:
            raise TfliteConversionError("RESHAPE to a 4-D tensor is not supported")
        target[0] = -1  # dynamic batch
        self.g.node("Reshape", [x, self.g.const(np.array(target, np.int64))], self.tensor_name(out))

    def op_concatenation(self, op: Any, ins: list[int], out: int) -> None:
        o = self.options(op, "ConcatenationOptions")
        rank = len(self.shape(out))
        axis = o.Axis() % rank
        nchw = all(i in self.g.nchw for i in ins)
        if nchw:
            axis = _NHWC_TO_NCHW.index(axis)
        elif any(i in self.g.nchw for i in ins):
            raise TfliteConversionError("CONCATENATION of NCHW and other tensors")
        y = self.g.node("Concat", [self.value(i) for i in ins], axis=axis)
        self.activation(y, o.FusedActivationFunction(), self.tensor_name(out))
        if nchw:
            self.g.nchw.add(out)

    # -- the model -----------------------------------------------------------------------
    def convert(self, outputs: Mapping[str, str], input_name: str) -> Any:
        onnx = _onnx()
        if self.sub.InputsLength() != 1:
            raise TfliteConversionError("only single-input TFLite models are supported")
        src = int(self.sub.Inputs(0))
        _, h, w, c = self.shape(src)
        by_name = {
            self.sub.Tensors(int(i)).Name().decode(): int(i) for i in self.sub.OutputsAsNumpy()
        }
        unknown = sorted(set(outputs) - set(by_name))
        if unknown:
            raise TfliteConversionError(
                f"the TFLite model has no outputs {unknown} ({sorted(by_name)})"
            )
        wanted = {by_name[k]: v for k, v in outputs.items()}
        self.g.node("Identity", [input_name], self.tensor_name(src))
        self.g.nchw.add(src)
        for i in self.needed(set(wanted)):
            self.convert_op(self.sub.Operators(i))
        graph_outputs = []
        for index, name in wanted.items():
            shape = list(self.shape(index))
            if index in self.g.nchw:
                shape = [shape[i] for i in _NHWC_TO_NCHW]
            shape[0] = "N"
            self.g.node("Identity", [self.tensor_name(index)], name)
            graph_outputs.append(
                onnx.helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT, shape)
            )
        graph = onnx.helper.make_graph(
            self.g.nodes,
            "converted",
            [
                onnx.helper.make_tensor_value_info(
                    input_name, onnx.TensorProto.FLOAT, ["N", c, h, w]
                )
            ],
            graph_outputs,
            self.g.initializers,
        )
        model = onnx.helper.make_model(
            graph,
            opset_imports=[onnx.helper.make_opsetid("", OPSET)],
            producer_name=CONVERTER_VERSION,
        )
        model.ir_version = 8
        onnx.checker.check_model(model)
        return model


def convert_tflite(data: bytes, outputs: Mapping[str, str], input_name: str = "input") -> Any:
    """TFLite flatbuffer bytes -> an ``onnx.ModelProto`` with an ``(N, C, H, W)`` input.

    ``outputs`` maps the TFLite output tensors to keep (by name) to their ONNX names; the
    rest of the graph is dropped. Raises :class:`TfliteConversionError` on unsupported ops.
    """
    return _Converter(data).convert(outputs, input_name)
