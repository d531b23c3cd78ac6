"""The dashboard's pure JavaScript modules (TRC/MOT parsers, DOF grouping, RMS comparison,
form checks), tested with Node's built-in runner: services/dashboard/web/test/."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[2] / "services" / "dashboard" / "web"


def test_web_unit_tests_pass() -> None:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed")
    result = subprocess.run(
        [node, "--test", "test/"], cwd=WEB, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
