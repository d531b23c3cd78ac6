"""The crash-safe SQLite broker transport, driven through kombu directly."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import pytest
from kombu import Connection

from services.worker.transport import restore_all

# kombu's own table models use a loader SQLAlchemy 2.1 deprecates; not ours to change.
pytestmark = pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy")

TRANSPORT = "services.worker.transport:Transport"


def _connection(url: str, visibility_timeout_s: float) -> Connection:
    return Connection(
        url, transport=TRANSPORT, transport_options={"visibility_timeout": visibility_timeout_s}
    )


def _rows(path: Path) -> list[tuple[int, int]]:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT id, visible FROM kombu_message ORDER BY id").fetchall()


def test_an_unacked_message_comes_back_after_the_visibility_timeout(tmp_path: Path) -> None:
    path = tmp_path / "broker.db"
    url = f"sqlite:///{path}"
    crashed = _connection(url, 0.5)
    crashed.SimpleQueue("q").put({"n": 1})
    taken = crashed.SimpleQueue("q").get(timeout=2)
    assert taken.payload == {"n": 1}
    assert [v for _, v in _rows(path)] == [0]  # taken: kept, invisible

    with _connection(url, 0.5) as other:
        queue = other.SimpleQueue("q")
        try:
            queue.get(timeout=0.1)
            raise AssertionError("a taken message was delivered twice at once")
        except queue.Empty:
            pass
        time.sleep(0.6)  # the first worker died without acking
        again = queue.get(timeout=2)
        assert again.payload == {"n": 1}
        again.ack()
        assert _rows(path) == []  # acked: deleted, not piled up
    crashed.release()


def test_restore_all_and_reject(tmp_path: Path) -> None:
    path = tmp_path / "broker.db"
    url = f"sqlite:///{path}"
    with _connection(url, 3600) as conn:
        queue = conn.SimpleQueue("q")
        queue.put({"n": 1})
        queue.put({"n": 2})
        first = queue.get(timeout=2)
        first.reject(requeue=True)  # visible again in place, not copied
        assert [v for _, v in _rows(path)] == [1, 1]
        queue.get(timeout=2)
        assert restore_all(url) == 1
        assert [v for _, v in _rows(path)] == [1, 1]
    assert restore_all(f"sqlite:///{tmp_path / 'none.db'}") == 0
