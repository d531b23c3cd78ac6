"""TFLite's sparse tensor format (``DENSIFY`` inputs) decoded to dense numpy arrays."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.errors import ModelAssetError


def _sparse_indices(vec_type: int, table: Any) -> np.ndarray:
    import tflite as tfl

    cls = {1: tfl.Int32Vector, 2: tfl.Uint16Vector, 3: tfl.Uint8Vector}.get(vec_type)
    if cls is None:
        raise ModelAssetError(f"unknown sparse index vector type {vec_type}")
    vec = cls()
    vec.Init(table.Bytes, table.Pos)
    return np.asarray(vec.ValuesAsNumpy(), dtype=np.int64)


def densify(values: np.ndarray, shape: tuple[int, ...], sparsity: Any) -> np.ndarray:
    """TFLite's sparse tensor format (dense and CSR dimensions, no block map) -> dense array."""
    if sparsity.BlockMapLength():
        raise ModelAssetError("block-sparse TFLite tensors are not supported")
    order = [int(d) for d in sparsity.TraversalOrderAsNumpy()]
    dense = np.zeros(shape, dtype=values.dtype)
    # Walk the dimensions in traversal order, carrying each stored value's coordinates.
    coords = np.zeros((1, 0), dtype=np.int64)
    for level, dim in enumerate(order):
        meta = sparsity.DimMetadata(level)
        if meta.Format() == 0:  # DENSE
            size = meta.DenseSize()
            coords = np.concatenate(
                [np.repeat(coords, size, axis=0), np.tile(np.arange(size), len(coords))[:, None]],
                axis=1,
            )
        else:  # SPARSE_CSR: segments[p]..segments[p + 1] of the indices belong to parent p
            seg = _sparse_indices(meta.ArraySegmentsType(), meta.ArraySegments())
            idx = _sparse_indices(meta.ArrayIndicesType(), meta.ArrayIndices())
            counts = np.diff(seg)
            coords = np.concatenate([np.repeat(coords, counts, axis=0), idx[:, None]], axis=1)
        del dim
    if len(coords) != values.size:
        raise ModelAssetError(
            f"sparse tensor has {values.size} values for {len(coords)} stored positions"
        )
    at = np.empty_like(coords)
    at[:, order] = coords
    dense[tuple(at.T)] = values.reshape(-1)
    return dense
