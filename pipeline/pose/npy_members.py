"""The ``.npy`` members of an NPZ, read by their headers and checked against the bytes stored.

An ``.npy`` header states a shape and a dtype, and ``numpy.load`` allocates what it states
before reading a byte of data: a 6.7 kB NPZ whose header claims ``(10**9, 25, 3)`` asks for
559 GiB. So nothing here trusts a header: a member's inflated size (the zip's directory,
which ``zipfile`` then holds the inflating to) must equal its header plus the data the header
declares, and the caller bounds that size before any array is loaded. Values are scanned in
fixed-size chunks, never loaded whole.
"""

from __future__ import annotations

import contextlib
import math
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pipeline.errors import KeypointFileError

_HEADER_READERS = {
    (1, 0): np.lib.format.read_array_header_1_0,
    (2, 0): np.lib.format.read_array_header_2_0,
}
#: Keypoint triples scanned at a time (1.5 MB of float64).
_CHUNK_ROWS = 65_536


@dataclass(frozen=True)
class NpyMember:
    """One ``.npy`` member: ``offset`` bytes of header, then ``shape`` of ``dtype``."""

    info: zipfile.ZipInfo
    shape: tuple[int, ...]
    dtype: np.dtype
    fortran_order: bool
    offset: int

    @property
    def data_bytes(self) -> int:
        return math.prod(self.shape) * self.dtype.itemsize


def npy_member(zf: zipfile.ZipFile, name: str, where: str) -> NpyMember:
    """The header of member ``name``, once it agrees with the member's stored size.
    KeypointFileError naming ``where`` (the file) and the fix otherwise."""
    info = zf.getinfo(name)
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        reader = _HEADER_READERS.get(version)
        if reader is None:
            raise KeypointFileError(
                f"{where}: {name} is .npy format {version}; save the file with numpy.savez"
            )
        shape, fortran_order, dtype = reader(fh)
        offset = fh.tell()
    if dtype.hasobject:
        raise KeypointFileError(f"{where}: {name} holds Python objects; save numbers or a string")
    member = NpyMember(info, tuple(int(n) for n in shape), dtype, bool(fortran_order), offset)
    stored = info.file_size - offset
    if stored != member.data_bytes:
        raise KeypointFileError(
            f"{where}: {name}'s header declares {dtype} {member.shape} ({member.data_bytes:,} "
            f"bytes) but the file holds {max(stored, 0):,} bytes of data; the file is "
            "truncated or its header was altered: save it again with numpy.savez"
        )
    return member


def _read_exactly(fh: zipfile.ZipExtFile, n: int, where: str) -> bytes:
    data = fh.read(n)
    if len(data) != n:
        raise KeypointFileError(f"{where}: the keypoints end early; save the file again")
    return data


def triples(zf: zipfile.ZipFile, member: NpyMember, where: str) -> Iterator[np.ndarray]:
    """The member's ``(..., 3)`` values as float chunks ``(n, 3)``, in bounded memory.

    In C order the last axis is fastest, so a chunk is whole triples; in Fortran order it is
    the slowest, so x, y and confidence are three blocks, read side by side.
    """
    count = math.prod(member.shape) // 3
    item = member.dtype.itemsize
    with contextlib.ExitStack() as stack:
        if member.fortran_order:
            handles = [stack.enter_context(zf.open(member.info)) for _ in range(3)]
            for c, fh in enumerate(handles):
                fh.seek(member.offset + c * count * item)
        else:
            handles = [stack.enter_context(zf.open(member.info))]
            handles[0].seek(member.offset)
        done = 0
        while done < count:
            n = min(_CHUNK_ROWS, count - done)
            if member.fortran_order:
                cols = [
                    np.frombuffer(_read_exactly(fh, n * item, where), member.dtype)
                    for fh in handles
                ]
                chunk = np.stack(cols, axis=1)
            else:
                raw = _read_exactly(handles[0], 3 * n * item, where)
                chunk = np.frombuffer(raw, member.dtype).reshape(n, 3)
            yield chunk.astype(float)
            done += n


@dataclass(frozen=True)
class ValueScan:
    """What the keypoints hold: how many are present (finite x, y and confidence > 0), and
    the largest absolute pixel coordinate among them (0 with none)."""

    present: int
    max_abs_px: float


def scan_triples(chunks: Iterator[np.ndarray]) -> ValueScan:
    present, largest = 0, 0.0
    for chunk in chunks:
        with np.errstate(invalid="ignore"):
            ok = (chunk[:, 2] > 0) & np.isfinite(chunk[:, :2]).all(axis=1)
        present += int(ok.sum())
        if ok.any():
            largest = max(largest, float(np.abs(chunk[ok, :2]).max()))
    return ValueScan(present, largest)
