"""`bench service` 2: upload throughput and the API's peak-RSS growth while a large
keypoints `.npz` streams in."""

from __future__ import annotations

import io
import time
import uuid
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from benchmarks.service_stack import (
    API,
    MB,
    RATE_HZ,
    SEED,
    ServiceBenchConfig,
    proc_status_kb,
)

# --- 2. upload ---


class _Sink:
    """A write-only, unseekable stream whose bytes are taken out as they come."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def write(self, data: bytes) -> int:
        self._buf += data
        return len(data)

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = bytes(self._buf)
        self._buf.clear()
        return out


def npz_stream(total_bytes: int, chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
    """A keypoints `.npz` (float32 body-25 `keypoints` of about `total_bytes`, `layout`,
    `fps`), produced chunk by chunk: zipfile writes to an unseekable sink (data descriptors),
    and the same 1 MiB block of frames is repeated, so memory stays at one chunk."""
    from pipeline.pose.layouts import BODY_25

    frame_bytes = BODY_25.n_keypoints * 3 * 4
    n_frames = max(1, total_bytes // frame_bytes)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header,
        {"descr": "<f4", "fortran_order": False, "shape": (n_frames, BODY_25.n_keypoints, 3)},
    )
    rng = np.random.default_rng(SEED)
    frames_per_chunk = max(1, chunk_bytes // frame_bytes)
    block = rng.uniform(0, 1280, (frames_per_chunk, BODY_25.n_keypoints, 3)).astype("<f4")
    block_bytes = memoryview(block.tobytes())

    def npy(value: Any) -> bytes:
        buf = io.BytesIO()
        np.save(buf, value)
        return buf.getvalue()

    sink = _Sink()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:  # type: ignore[arg-type]
        with zf.open("keypoints.npy", "w", force_zip64=True) as entry:
            entry.write(header.getvalue())
            remaining = n_frames * frame_bytes
            while remaining > 0:
                n = min(remaining, len(block_bytes))
                entry.write(block_bytes[:n])
                remaining -= n
                yield sink.take()
        zf.writestr("layout.npy", npy(np.str_(BODY_25.name)))
        zf.writestr("fps.npy", npy(np.float64(RATE_HZ)))
    yield sink.take()


def measure_upload(
    base: str, token: str, trial_id: int, api_pid: int, config: ServiceBenchConfig
) -> dict[str, float]:
    boundary = uuid.uuid4().hex
    sent = 0

    def body() -> Iterator[bytes]:
        nonlocal sent
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="kind"\r\n\r\nkeypoints\r\n'
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.npz"'
            "\r\nContent-Type: application/octet-stream\r\n\r\n"
        ).encode()
        for chunk in npz_stream(config.upload_bytes):
            sent += len(chunk)
            yield chunk
        yield f"\r\n--{boundary}--\r\n".encode()

    try:  # reset the peak RSS to the current RSS (Linux >= 4.0), so "before" is now
        Path(f"/proc/{api_pid}/clear_refs").write_text("5")
    except OSError:
        pass
    hwm_before = proc_status_kb(api_pid, "VmHWM")
    headers = {
        "Authorization": f"Bearer {token}",
        "Content-Type": f"multipart/form-data; boundary={boundary}",
    }
    with httpx.Client(base_url=base, timeout=httpx.Timeout(config.timeout_s)) as client:
        t0 = time.perf_counter()
        r = client.put(f"{API}/trials/{trial_id}/uploads/cam0", content=body(), headers=headers)
        seconds = time.perf_counter() - t0
    if r.status_code not in (200, 201):
        raise RuntimeError(f"upload failed: {r.status_code} {r.text[:500]}")
    stored = r.json()["size_bytes"]
    if stored != sent:
        raise RuntimeError(f"upload stored {stored} bytes of {sent}")
    hwm_after = proc_status_kb(api_pid, "VmHWM")
    return {
        "bytes": sent,
        "seconds": seconds,
        "mb_per_s": sent / MB / seconds,
        "api_peak_rss_before_mb": hwm_before * 1024 / MB,
        "api_peak_rss_after_mb": hwm_after * 1024 / MB,
        "api_peak_rss_growth_mb": (hwm_after - hwm_before) * 1024 / MB,
    }
