"""The CLI starts without its heavy dependencies: `--help` imports no OpenSim, onnxruntime,
OpenCV or torch, and each command's module is imported only when that command is asked for."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import typer
from typer.core import TyperGroup
from typer.testing import CliRunner

from services.cli.main import COMMANDS, app

ROOT = Path(__file__).resolve().parents[3]
#: Never needed to print help or to parse arguments.
HEAVY = ("opensim", "onnxruntime", "cv2", "torch", "sqlalchemy", "fastapi", "celery")

_PROBE = """
import json, sys
from services.cli.main import app
try:
    app(sys.argv[1:], prog_name="markerflow")
except SystemExit as exc:
    code = exc.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _modules_after(*args: str) -> set[str]:
    """The top-level packages imported by a fresh `markerflow ARGS` (its exit code is 0)."""
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["code"] in (0, None), done.stderr
    return {m.split(".")[0] for m in result["modules"]}


def test_help_imports_no_heavy_dependency() -> None:
    loaded = _modules_after("--help")
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))
    # No command module either: --help lists them from services.cli.main.COMMANDS.
    assert "numpy" not in loaded


@pytest.mark.parametrize("command", ["process", "kinematics", "enhance", "demo", "sample"])
def test_a_commands_help_imports_no_heavy_dependency(command: str) -> None:
    loaded = _modules_after(command, "--help")
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_help_lists_every_command_with_its_own_short_help() -> None:
    result = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    for entry in COMMANDS:
        assert entry.name in result.output and entry.help in result.output


@pytest.mark.parametrize("entry", COMMANDS, ids=lambda e: e.name)
def test_each_row_is_the_command_it_names(entry) -> None:
    """The table's short help is the command's own (its docstring, or its group's help)."""
    group = typer.main.get_command(app)
    assert isinstance(group, TyperGroup)
    ctx = typer.Context(group)
    command = group.get_command(ctx, entry.name)
    assert command is not None and command.name == entry.name
    assert (command.help or "").split("\n\n")[0].replace("\n", " ") == entry.help
    assert isinstance(command, TyperGroup) == (entry.kind == "group")


def test_an_unknown_command_still_suggests_the_near_one() -> None:
    result = CliRunner().invoke(app, ["proces"])
    assert result.exit_code != 0
    assert "process" in result.output
