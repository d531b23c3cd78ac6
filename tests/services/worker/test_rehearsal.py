"""The worker's rehearsal of a task's bookkeeping (services.worker.rehearsal), in process."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path

import pytest

from services.settings import get_settings
from services.worker import rehearsal


@pytest.fixture(autouse=True)
def settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """A worker's settings on a data dir that the rehearsal must leave alone, and a temporary
    folder of the test's own."""
    monkeypatch.setenv("MARKERFLOW_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MARKERFLOW_SECRET_KEY", "rehearsal-tests-secret-value")
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("tempfile.tempdir", None)  # TMPDIR is read again
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def test_the_rehearsal_takes_two_runs_to_done_and_leaves_nothing_behind(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="services.worker"):
        seconds = rehearsal.rehearse()
    # A warning would mean a task skipped or failed: part of the bookkeeping went unrehearsed.
    assert [r.getMessage() for r in caplog.records] == []
    assert seconds > 0
    # Its database and store were its own, in a folder that is gone: the real ones untouched.
    assert list((tmp_path / "tmp").iterdir()) == []
    assert not (tmp_path / "data").exists()


def test_a_failing_rehearsal_is_only_logged(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def broken(*_: object, **__: object) -> dict:
        raise OSError("disk full")

    monkeypatch.setattr(rehearsal.tasks, "finalize_run", broken)
    with caplog.at_level(logging.WARNING, logger="services.worker"):
        rehearsal.rehearse()
    assert any("disk full" in r.getMessage() for r in caplog.records)
