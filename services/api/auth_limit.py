"""A limit on failed authentication that slows the guesser and spares everyone else.

A wrong token (a missing one is no guess, and is not counted) counts twice: against its
client address, and against that address with the token's clear prefix (the part tokens
are looked up by). The caller (services.api.deps) checks a presented token before it asks
the limiter anything, so a valid token is never refused, whatever others at its address
(a lab behind one NAT) have sent. Past `max_failures` within `window_s` seconds:
- the same prefix from the same address is refused before it is looked up (`retry_after_s`
  with the prefix), so one key guessed again and again costs no database work;
- any wrong token from the address gets 429 instead of 401 (`retry_after_s` without), so
  guesses that change the prefix each time are told to back off too.
Both answer with `Retry-After` until the oldest failure leaves the window.

In-process (per API process): enough to make guessing tokens slow (a token has 256 random
bits), with no shared store to run. The address is the socket's peer: behind a reverse proxy,
start `markerflow serve --forwarded-allow-ips <the proxy's address>` so the client's own
address (its `X-Forwarded-For`) counts; no one else's forwarded header is believed.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

#: Keys tracked at most per table; the stalest are forgotten first (bounded memory under a
#: flood, and prefixes churned by a guesser never push out the addresses).
MAX_KEYS = 10_000


class _Window:
    """Failure times per key within the last `window_s` seconds, at most `keep` per key."""

    def __init__(self, keep: int, window_s: float) -> None:
        self.keep = keep
        self.window_s = window_s
        self._times: dict[tuple[str, ...], deque[float]] = {}

    def recent(self, key: tuple[str, ...], now: float) -> deque[float] | None:
        times = self._times.get(key)
        if times is None:
            return None
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._times[key]
            return None
        return times

    def add(self, key: tuple[str, ...], now: float) -> None:
        times = self.recent(key, now)
        if times is None:
            if len(self._times) >= MAX_KEYS:
                self._times.pop(next(iter(self._times)))
            times = self._times[key] = deque()
        times.append(now)
        while len(times) > self.keep:
            times.popleft()


class FailedAuthLimiter:
    def __init__(self, max_failures: int, window_s: float = 60.0) -> None:
        self.max_failures = max_failures
        self.window_s = window_s
        self._by_address = _Window(max_failures, window_s)
        self._by_prefix = _Window(max_failures, window_s)
        self._lock = threading.Lock()

    def retry_after_s(self, client: str, prefix: str | None = None) -> int | None:
        """Seconds until `client` may send a wrong token again (with `prefix`: a token with
        that prefix), or None if it may now."""
        now = time.monotonic()
        table, key = (
            (self._by_address, (client,)) if prefix is None else (self._by_prefix, (client, prefix))
        )
        with self._lock:
            times = table.recent(key, now)
            if times is None or len(times) < self.max_failures:
                return None
            return max(1, math.ceil(times[0] + self.window_s - now))

    def failed(self, client: str, prefix: str) -> None:
        now = time.monotonic()
        with self._lock:
            self._by_address.add((client,), now)
            self._by_prefix.add((client, prefix), now)
