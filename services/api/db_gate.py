"""At most DB_SESSIONS requests of one API process use the database at once.

Sync routes and the database work of non-GET requests each take a thread from anyio's pool
(API_THREADS), and a request keeps its pooled connection between those hops. Unbounded, 200
clients checked out every connection and then waited for threads held by requests waiting
for a connection: a deadlock until the pool timed out. Requests wait for the gate on the
event loop, holding neither a thread nor a connection, and a request inside it always finds
both. (A GET's reads run on the event loop itself, see services.api.deps, but hold a pooled
connection across their awaits all the same, so they pass the gate too.)
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread

from services.db.engine import POOL_SIZE

API_THREADS = 40
DB_SESSIONS = POOL_SIZE

# Room for the threads of requests that use no database (health, static files).
assert DB_SESSIONS < API_THREADS


def set_thread_limit() -> None:
    """Pin anyio's thread pool for the running event loop (the default is 40 too)."""
    anyio.to_thread.current_default_thread_limiter().total_tokens = API_THREADS


class DbGate:
    """A semaphore per event loop (TestClient runs each call in a loop of its own)."""

    def __init__(self, capacity: int = DB_SESSIONS) -> None:
        self.capacity = capacity
        self._loop: asyncio.AbstractEventLoop | None = None
        self._semaphore: asyncio.Semaphore | None = None

    def _current(self) -> asyncio.Semaphore:
        loop = asyncio.get_running_loop()
        if self._semaphore is None or self._loop is not loop:
            self._loop, self._semaphore = loop, asyncio.Semaphore(self.capacity)
        return self._semaphore

    @asynccontextmanager
    async def held(self) -> AsyncIterator[DbLease]:
        semaphore = self._current()
        await semaphore.acquire()
        lease = DbLease(semaphore)
        try:
            yield lease
        finally:
            lease.release()


class DbLease:
    """One request's place in the gate. `paused()` gives it up while the request does
    long work without the database (an upload streaming in), then takes it back."""

    def __init__(self, semaphore: asyncio.Semaphore) -> None:
        self._semaphore = semaphore
        self._held = True

    def release(self) -> None:
        if self._held:
            self._held = False
            self._semaphore.release()

    @asynccontextmanager
    async def paused(self) -> AsyncIterator[None]:
        self.release()
        try:
            yield
        finally:
            await self._semaphore.acquire()
            self._held = True
