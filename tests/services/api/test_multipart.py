"""The streaming form reader on its own: chunking, field order, limits and cleanup."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

from services.api.multipart import MultipartError, receive_file
from services.storage import CHUNK_BYTES, LocalArtifactStore, StoredObject, UploadTooLargeError
from tests.services.api.factory import stored_files

BOUNDARY = "----boundary42"
CONTENT_TYPE = f"multipart/form-data; boundary={BOUNDARY}"


class ChunkRecordingStore(LocalArtifactStore):
    def __init__(self, root: Path) -> None:
        super().__init__(root)
        self.chunk_sizes: list[int] = []

    def put_stream(
        self, key: str, chunks: Iterable[bytes], *, max_bytes: int | None = None
    ) -> StoredObject:
        def spy() -> Iterator[bytes]:
            for chunk in chunks:
                self.chunk_sizes.append(len(chunk))
                yield chunk

        return super().put_stream(key, spy(), max_bytes=max_bytes)


def _form(payload: bytes, *, kind_first: bool = True) -> bytes:
    kind = f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="kind"\r\n\r\nvideo\r\n'.encode()
    file = (
        (
            f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="file"; filename="a.mp4"\r\n'
            "Content-Type: video/mp4\r\n\r\n"
        ).encode()
        + payload
        + b"\r\n"
    )
    parts = [kind, file] if kind_first else [file, kind]
    return b"".join(parts) + f"--{BOUNDARY}--\r\n".encode()


def _split(data: bytes, size: int) -> Iterator[bytes]:
    for start in range(0, len(data), size):
        yield data[start : start + size]


def test_file_reaches_the_store_in_mebibyte_chunks(tmp_path: Path) -> None:
    store = ChunkRecordingStore(tmp_path)
    payload = os.urandom(3 * CHUNK_BYTES + 12345)
    seen: list[tuple[dict[str, str], str]] = []

    def choose_key(fields: dict[str, str], filename: str) -> str:
        seen.append((fields, filename))
        return "uploads/x.mp4"

    received = receive_file(
        _split(_form(payload), 65536),
        CONTENT_TYPE,
        store=store,
        choose_key=choose_key,
        max_bytes=10 * CHUNK_BYTES,
    )
    assert seen == [({"kind": "video"}, "a.mp4")]
    assert received.fields == {"kind": "video"} and received.stored.size == len(payload)
    assert (tmp_path / "uploads/x.mp4").read_bytes() == payload
    assert all(size >= CHUNK_BYTES for size in store.chunk_sizes[:-1])
    assert max(store.chunk_sizes) < CHUNK_BYTES + 65536


def test_fields_after_the_file_are_collected(tmp_path: Path) -> None:
    store = LocalArtifactStore(tmp_path)
    received = receive_file(
        _split(_form(b"abc", kind_first=False), 7),
        CONTENT_TYPE,
        store=store,
        choose_key=lambda fields, name: "k/f.mp4",
        max_bytes=100,
    )
    assert received.fields == {"kind": "video"} and received.filename == "a.mp4"


@pytest.mark.parametrize(
    ("body", "field"),
    [
        (_form(b"x")[:-30], "file"),  # ends inside the form
        (_form(b"x").replace(b'name="kind"', b'name="file"'), "file"),  # two files
        (b"garbage without boundary", "file"),
    ],
)
def test_bad_forms_leave_nothing(tmp_path: Path, body: bytes, field: str) -> None:
    store = LocalArtifactStore(tmp_path)
    with pytest.raises(MultipartError) as caught:
        receive_file(
            iter([body]),
            CONTENT_TYPE,
            store=store,
            choose_key=lambda f, n: "k/f.mp4",
            max_bytes=100,
        )
    assert caught.value.field == field
    assert stored_files(tmp_path) == []


def test_limit_and_content_type(tmp_path: Path) -> None:
    store = LocalArtifactStore(tmp_path)
    with pytest.raises(UploadTooLargeError):
        receive_file(
            _split(_form(os.urandom(5000)), 1000),
            CONTENT_TYPE,
            store=store,
            choose_key=lambda f, n: "k/f.mp4",
            max_bytes=4096,
        )
    assert stored_files(tmp_path) == []
    with pytest.raises(MultipartError) as caught:
        receive_file(iter([b""]), "application/json", store=store, choose_key=str, max_bytes=1)
    assert caught.value.field == "content-type"
