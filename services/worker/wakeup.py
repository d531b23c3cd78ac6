"""Wake-ups for the embedded SQLite broker: a sender tells idle workers that work is there.

SQLite cannot notify another process of a new row, so a worker polls the broker; every step of
a run then waits up to a polling interval to be picked up. Here each consuming worker binds a
Unix datagram socket in a folder beside the broker file (``broker.db.wake/``), and whoever
puts a message (the API, or a worker queuing a chain's next step) sends one byte to every
socket there once it has committed. A worker waits on its socket, not on a timer; the polling
interval remains only as a fallback (a redelivered message, a socket path too long for Unix).

A datagram sent between a worker's look at the queues and its wait stays in the socket's
buffer, so no wake-up is lost. Sockets of dead workers refuse datagrams and are removed.

A put is not the only moment a worker can take work: with `worker_prefetch_multiplier=1` a
worker that still holds an unacked task may not take another, so the put's wake-up finds it
full and it waits again. Its own ack frees the slot (on another thread, in a prefork pool's
result handler), so the ack pokes the worker's socket too (:meth:`Waiter.poke`); otherwise
each step of a chain would wait a whole polling interval after the one before it.
"""

from __future__ import annotations

import errno
import logging
import os
import select
import socket
import uuid
from pathlib import Path

from sqlalchemy.engine import make_url

log = logging.getLogger(__name__)

#: AF_UNIX paths are limited to 108 bytes on Linux (with the terminating NUL).
_MAX_PATH = 107


def wake_dir(broker_url: str) -> Path | None:
    """The wake-up folder of a SQLite broker URL; None for any other database."""
    url = make_url(broker_url)
    if not url.drivername.startswith("sqlite") or not url.database:
        return None
    if url.database == ":memory:":
        return None
    return Path(url.database).with_name(Path(url.database).name + ".wake")


def notify(folder: Path | None) -> int:
    """Wake every worker waiting on ``folder``; returns how many sockets took the byte."""
    if folder is None:
        return 0
    try:
        entries = list(os.scandir(folder))
    except FileNotFoundError:
        return 0
    woken = 0
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.setblocking(False)
        for entry in entries:
            if not entry.name.endswith(".sock"):
                continue
            try:
                s.sendto(b"w", entry.path)
                woken += 1
            except BlockingIOError:
                woken += 1  # its buffer is full of wake-ups already
            except (ConnectionRefusedError, FileNotFoundError):
                Path(entry.path).unlink(missing_ok=True)  # its worker is gone
            except OSError as exc:
                log.debug("could not wake %s: %s", entry.path, exc)
    return woken


class Waiter:
    """One consumer's socket: :meth:`wait` returns on a wake-up or after ``timeout_s``."""

    def __init__(self, folder: Path) -> None:
        self.path: Path | None = None
        self._sock: socket.socket | None = None
        # Pokes come from other threads of this process (an ack); they send on a socket of theirs.
        self._poker = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._poker.setblocking(False)
        path = folder / f"{os.getpid()}-{uuid.uuid4().hex[:8]}.sock"
        if len(os.fsencode(path)) > _MAX_PATH:
            log.warning("broker wake-up socket path too long (%s); polling instead", path)
            # Senders cannot reach it, but this process's pokes still can.
            self._poker.close()
            self._sock, self._poker = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
            self._sock.setblocking(False)
            self._poker.setblocking(False)
            return
        folder.mkdir(parents=True, exist_ok=True)
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(str(path))
        self._sock, self.path = sock, path

    def poke(self) -> None:
        """Wake this waiter from any thread of its process (it has room for work again)."""
        try:
            if self.path is None:
                self._poker.send(b"p")
            else:
                self._poker.sendto(b"p", str(self.path))
        except BlockingIOError:
            pass  # its buffer holds wake-ups already
        except OSError as exc:  # closed meanwhile: nobody waits any more
            log.debug("could not poke %s: %s", self.path, exc)

    def wait(self, timeout_s: float) -> bool:
        """True if woken; drains every pending wake-up."""
        if self._sock is None:
            select.select([], [], [], timeout_s)
            return False
        ready, _, _ = select.select([self._sock], [], [], timeout_s)
        if not ready:
            return False
        while True:
            try:
                self._sock.recv(64)
            except BlockingIOError:
                return True
            except OSError as exc:
                if exc.errno == errno.EINTR:
                    continue
                raise

    def close(self) -> None:
        self._poker.close()
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        if self.path is not None:
            self.path.unlink(missing_ok=True)
            self.path = None
