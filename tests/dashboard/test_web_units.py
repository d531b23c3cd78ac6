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


def test_the_forms_run_limits_are_the_api_schemas() -> None:
    """validate.js's RUN_LIMITS use the run config's key paths and the bounds the API's
    generated RunOverrides schema shows (pipeline/config.py LIMITS)."""
    import re

    from services.api.schemas.runs import RunOverrides

    text = (WEB / "src" / "upload" / "validate.js").read_text()
    block = text[text.index("RUN_LIMITS = {") : text.index("};", text.index("RUN_LIMITS = {"))]
    entries = re.findall(r"'([\w.]+)': \{ gt: ([\d.]+), le: ([\d.]+)", block)
    assert entries
    schema = RunOverrides.model_json_schema()
    for path, gt, le in entries:
        head, leaf = path.split(".")
        ref = next(a["$ref"] for a in schema["properties"][head]["anyOf"] if "$ref" in a)
        prop = schema["$defs"][ref.rsplit("/", 1)[1]]["properties"][leaf]
        number = next(a for a in prop["anyOf"] if a.get("type") == "number")
        assert (number["exclusiveMinimum"], number["maximum"]) == (float(gt), float(le))
