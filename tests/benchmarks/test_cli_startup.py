"""bench speed's start-up numbers: each is measured on a real fresh `markerflow` process."""

from pathlib import Path

from benchmarks.cli_startup import cli_startup


def test_start_up_is_timed_per_command_until_its_work_starts(tmp_path: Path) -> None:
    # No session there: had `process` gone past its function's entry, it would have failed.
    result = cli_startup(tmp_path / "no-session", repeats=1)
    assert set(result) == {"help", "process_help", "process_work_starts"}
    assert all(0 < v < 60 for v in result.values()), result
