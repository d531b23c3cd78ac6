"""onnxruntime sessions for pose and person-detector models: loaded lazily, once per process.

Every session gets an explicit providers list (CUDA when onnxruntime has it, CPU as the
fallback) and an explicit thread count, so worker processes don't oversubscribe cores.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import onnxruntime as ort
from onnxruntime.capi import onnxruntime_pybind11_state as ort_state

from models.registry import sha256_of
from pipeline.errors import PoseModelError
from pipeline.onnx_providers import providers

#: What onnxruntime raises for a file it cannot load or run (they derive from Exception).
ORT_ERRORS: tuple[type[Exception], ...] = (
    ort_state.Fail,
    ort_state.InvalidArgument,
    ort_state.InvalidGraph,
    ort_state.InvalidProtobuf,
    ort_state.NoSuchFile,
    ort_state.NotImplemented,
    ort_state.RuntimeException,
)


def _options(threads: int) -> ort.SessionOptions:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return opts


def _load(path: Path, threads: int, chosen: list[str]) -> ort.InferenceSession:
    if not path.is_file():
        raise PoseModelError(f"no ONNX file at {path}")
    try:
        return ort.InferenceSession(str(path), sess_options=_options(threads), providers=chosen)
    except ORT_ERRORS as exc:
        raise PoseModelError(f"onnxruntime cannot load {path}: {exc}") from exc


def inspect_session(path: Path) -> ort.InferenceSession:
    """A CPU-only, single-thread session for reading a model's signature (not cached)."""
    return _load(path, 1, ["CPUExecutionProvider"])


@lru_cache(maxsize=8)
def verified_session(path: Path, sha256: str, threads: int) -> ort.InferenceSession:
    """The process-wide session of ``path``, after checking the file against its card's sha256."""
    if path.is_file() and sha256_of(path) != sha256:
        raise PoseModelError(
            f"{path} does not match the sha256 recorded in its card.json; the file changed "
            "after it was registered: register it again (markerflow models add-pose ... --force)"
        )
    return _load(path, threads, providers())


def signature(session: ort.InferenceSession) -> str:
    """``in: name[1, 3, 256, 192]; out: ...`` for error messages."""

    def fmt(args: list[ort.NodeArg]) -> str:
        return ", ".join(f"{a.name}{list(a.shape)}" for a in args)

    return f"inputs {fmt(session.get_inputs())}; outputs {fmt(session.get_outputs())}"


def run_batched(session: ort.InferenceSession, x: np.ndarray, batch_size: int) -> list[np.ndarray]:
    """Run ``(N, ...)`` inputs in chunks the model's batch axis allows -> its outputs, ``(N, ...)``.

    A dynamic batch axis takes ``batch_size`` at a time; a fixed one takes exactly its size
    (the last chunk is padded with copies and trimmed).
    """
    name = session.get_inputs()[0].name
    fixed = session.get_inputs()[0].shape[0]
    step = fixed if isinstance(fixed, int) and fixed > 0 else max(1, batch_size)
    parts: list[list[np.ndarray]] = []
    for start in range(0, x.shape[0], step):
        chunk = x[start : start + step]
        n = chunk.shape[0]
        if isinstance(fixed, int) and n < fixed:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], fixed - n, axis=0)])
        try:
            outs = session.run(None, {name: chunk})
        except ORT_ERRORS as exc:
            raise PoseModelError(
                f"onnxruntime failed on a {list(chunk.shape)} input ({signature(session)}): {exc}"
            ) from exc
        parts.append([o[:n] for o in outs])
    return [np.concatenate(p, axis=0) for p in zip(*parts, strict=True)]
