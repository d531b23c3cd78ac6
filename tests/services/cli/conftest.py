"""The command modules, imported before any test runs, as a real `markerflow` process does.

Commands are imported lazily (services.cli.lazy_group): the first CliRunner.invoke of a command
would import its module inside the runner's environment, and a rich Console made at import
keeps that run's COLUMNS for every later test in the process.
"""

from services.cli.main import COMMANDS

for _entry in COMMANDS:
    _entry.load()
