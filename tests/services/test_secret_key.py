"""The key that signs video links: never a default, made on first start and kept private."""

from __future__ import annotations

import os
import socket
import stat
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from services.settings import SECRET_FILE, Settings, kept_secret

ROOT = Path(__file__).resolve().parents[2]


def test_unset_key_is_made_once_private_and_shared(tmp_path: Path) -> None:
    first = Settings(data_dir=tmp_path, environment="local")
    assert first.secret_key is None
    key = first.signing_key()
    path = tmp_path / SECRET_FILE
    assert len(key) >= 32 and path.read_bytes().strip() == key
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    # Another process's settings over the same data dir (the worker, a restart) sign alike.
    assert Settings(data_dir=tmp_path, environment="local").signing_key() == key
    # A different install gets a different key.
    assert Settings(data_dir=tmp_path / "other", environment="local").signing_key() != key


def test_loosened_key_file_is_tightened_and_a_short_one_refused(tmp_path: Path) -> None:
    path = tmp_path / SECRET_FILE
    key = kept_secret(path)
    path.chmod(0o644)
    assert kept_secret(path) == key
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    path.write_text("tiny\n")
    with pytest.raises(ValueError, match="delete the file"):
        kept_secret(path)


def test_concurrent_first_starts_agree_on_one_key(tmp_path: Path) -> None:
    path = tmp_path / SECRET_FILE
    with ThreadPoolExecutor(8) as pool:
        keys = set(pool.map(lambda _: kept_secret(path), range(32)))
    assert len(keys) == 1
    assert [p.name for p in tmp_path.iterdir()] == [SECRET_FILE]  # no temporary left behind


def test_explicit_key_wins_and_writes_nothing(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, secret_key="an-explicit-key-0123456789")
    assert settings.signing_key() == b"an-explicit-key-0123456789"
    assert not (tmp_path / SECRET_FILE).exists()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.mark.slow
def test_serve_on_all_addresses_with_no_key_makes_one(tmp_path: Path) -> None:
    """`markerflow serve --host 0.0.0.0` with no MARKERFLOW_SECRET_KEY starts with a fresh
    random key of its own (mode 600), never the old default."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MARKERFLOW_")}
    env.update(MARKERFLOW_DATA_DIR=str(tmp_path / "data"), MARKERFLOW_ENVIRONMENT="local")
    port = _free_port()
    command = [str(Path(sys.executable).with_name("markerflow")), "serve", "--host", "0.0.0.0"]
    proc = subprocess.Popen(
        [*command, "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            try:
                if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=2).is_success:
                    break
            except httpx.TransportError:
                time.sleep(0.5)
        else:
            pytest.fail("serve did not become healthy in 90 s")
        path = tmp_path / "data" / SECRET_FILE
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        assert len(path.read_bytes().strip()) >= 32
    finally:
        proc.terminate()
        proc.wait(timeout=60)
