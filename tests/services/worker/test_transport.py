"""The crash-safe SQLite broker transport, driven through kombu directly."""

from __future__ import annotations

import multiprocessing
import sqlite3
import threading
import time
from pathlib import Path

import pytest
from kombu import Connection

from services.settings import Settings
from services.worker.app import create_celery
from services.worker.transport import restore_all
from services.worker.wakeup import Waiter, notify, wake_dir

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


def _put_now(url: str) -> None:
    with _connection(url, 3600) as conn:
        conn.SimpleQueue("q").put({"sent": time.time()})


def test_a_waiting_worker_is_woken_by_a_put_from_another_process(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'broker.db'}"
    polling_s = 8.0  # the fallback: were the consumer only polling, it would see it this late
    consumer = Connection(
        url,
        transport=TRANSPORT,
        transport_options={"visibility_timeout": 3600, "polling_interval": polling_s},
    )
    with consumer:
        queue = consumer.SimpleQueue("q")
        with pytest.raises(queue.Empty):
            queue.get(timeout=0.2)  # an empty poll: the consumer now waits on its socket
        assert len(list((tmp_path / "broker.db.wake").glob("*.sock"))) == 1
        sender = multiprocessing.get_context("spawn").Process(target=_put_now, args=(url,))
        sender.start()
        message = queue.get(timeout=60)
        latency_s = time.time() - message.payload["sent"]
        sender.join(10)
        message.ack()
        # Only polling, it would have been seen up to 8 s late; woken, within milliseconds
        # (a second allows for a loaded machine).
        assert latency_s < 1.0, latency_s
    assert list((tmp_path / "broker.db.wake").glob("*.sock")) == []  # closed: removed


def test_a_dead_workers_socket_is_dropped(tmp_path: Path) -> None:
    folder = tmp_path / "broker.db.wake"
    alive = Waiter(folder)
    dead = Waiter(folder)
    dead_path = dead.path
    assert dead_path is not None
    dead._sock.close()  # its process died: the file stays, nobody reads it
    assert notify(folder) == 1
    assert not dead_path.exists()
    assert alive.wait(0.0) is True and alive.wait(0.0) is False  # woken once, drained
    alive.close()
    assert wake_dir("sqlite:////data/broker.db") == Path("/data/broker.db.wake")
    assert wake_dir("postgresql://u@h/db") is None


def test_a_waiter_is_poked_from_another_thread_also_where_senders_cannot_reach_it(
    tmp_path: Path,
) -> None:
    # An ack (on the pool's result thread) pokes the consumer it freed a prefetch slot for.
    too_long = tmp_path / ("x" * 120)  # no Unix socket path that long: senders cannot wake it
    for folder in (tmp_path / "broker.db.wake", too_long):
        waiter = Waiter(folder)
        assert waiter.wait(0.0) is False
        poker = threading.Thread(target=waiter.poke)
        poker.start()
        poker.join()
        assert waiter.wait(60.0) is True and waiter.wait(0.0) is False
        waiter.close()
    assert not too_long.exists()  # it never made the folder it could not use


def _journal_mode(path: Path) -> str:
    with sqlite3.connect(path) as db:
        return db.execute("PRAGMA journal_mode").fetchone()[0]


def test_the_broker_and_the_embedded_results_use_sqlite_wal(tmp_path: Path) -> None:
    # Each put, take and ack commits: in the default journal, each of those syncs twice.
    path = tmp_path / "broker.db"
    with _connection(f"sqlite:///{path}", 3600) as conn:
        conn.SimpleQueue("q").put({"n": 1})
    assert _journal_mode(path) == "wal"

    settings = Settings(
        data_dir=tmp_path / "data",
        redis_url=None,
        environment="test",
        secret_key="test-signing-key-s32-abcdef",
    )
    settings.ensure_dirs()
    app = create_celery(settings)
    app.backend.get_task_meta("nobody")
    assert settings.result_backend.startswith("db+sqlite:///")
    assert _journal_mode(Path(settings.result_backend.removeprefix("db+sqlite:///"))) == "wal"
