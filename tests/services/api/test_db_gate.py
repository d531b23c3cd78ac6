"""The DbGate under concurrency, in process: many more requests than threads and pooled
connections finish (no thread/connection deadlock), and an upload streaming its body does
not hold the gate."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Coroutine
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, TypeVar

import httpx
import pytest

from services.api.app import create_app
from services.api.db_gate import API_THREADS, DbGate
from services.queue_contract import RecordingDispatcher
from services.settings import Settings
from services.storage import LocalArtifactStore
from tests.services.api.factory import API, Account, Api, video_bytes

pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")

T = TypeVar("T")


def _run(coro: Coroutine[Any, Any, T]) -> T:
    """asyncio.run on a thread of its own: the browser tests leave a loop running on this one."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        return pool.submit(asyncio.run, coro).result()


def _client(settings: Settings, store: LocalArtifactStore, gate: DbGate) -> httpx.AsyncClient:
    app = create_app(settings, store=store, dispatcher=RecordingDispatcher())
    app.state.db_gate = gate
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://mf")


def test_five_times_more_requests_than_threads_all_succeed(
    api: Api, alice: Account, settings: Settings, store: LocalArtifactStore
) -> None:
    session = api.session(alice)
    trial = api.trial(alice, session["id"])
    paths = [f"{API}/sessions", f"{API}/trials/{trial['id']}", f"{API}/trials/{trial['id']}/runs"]
    n = 5 * API_THREADS

    async def burst() -> list[int]:
        async with _client(settings, store, DbGate()) as client:
            responses = await asyncio.gather(
                *(client.get(paths[i % 3], headers=alice.headers) for i in range(n))
            )
        return [r.status_code for r in responses]

    # Without the gate this deadlocked until the pool's 30 s checkout timeout, then 500s.
    codes = _run(asyncio.wait_for(burst(), timeout=25))
    assert codes == [200] * n


def test_an_upload_streaming_in_frees_its_place_in_the_gate(
    api: Api, alice: Account, settings: Settings, store: LocalArtifactStore, tmp_path: Path
) -> None:
    trial = api.trial(alice, api.session(alice)["id"])
    boundary = "mfgate"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="cam0.mp4"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    video = video_bytes(tmp_path)
    tail = f"\r\n--{boundary}--\r\n".encode()

    async def scenario() -> tuple[int, int]:
        halfway = asyncio.Event()
        go_on = asyncio.Event()

        async def body() -> AsyncIterator[bytes]:
            yield head + video[:100]
            halfway.set()
            await go_on.wait()
            yield video[100:] + tail

        async with _client(settings, store, DbGate(capacity=1)) as client:
            upload = asyncio.create_task(
                client.put(
                    f"{API}/trials/{trial['id']}/uploads/cam0",
                    content=body(),
                    headers={
                        **alice.headers,
                        "Content-Type": f"multipart/form-data; boundary={boundary}",
                    },
                )
            )
            await asyncio.wait_for(halfway.wait(), timeout=10)
            # The gate has one place and the upload is mid-body: a read still gets through.
            read = await asyncio.wait_for(
                client.get(f"{API}/sessions", headers=alice.headers), timeout=10
            )
            assert not upload.done()
            go_on.set()
            put = await asyncio.wait_for(upload, timeout=20)
        return read.status_code, put.status_code

    assert _run(scenario()) == (200, 201)
