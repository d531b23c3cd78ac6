"""Which onnxruntime execution providers the pose model and the enhancer run on: shared by the
two stages, so neither imports the other for it."""

from __future__ import annotations

import onnxruntime as ort


def providers() -> list[str]:
    """CUDA when onnxruntime has it, always with CPU as the fallback."""
    available = ort.get_available_providers()
    chosen = [p for p in ("CUDAExecutionProvider",) if p in available]
    return chosen + ["CPUExecutionProvider"]
