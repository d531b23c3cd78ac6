"""A Typer group whose commands are imported only when one of them runs.

Typer builds every command's click object, and so imports every command module, before it
parses a single argument: `markerflow --help` paid the imports of OpenSim, onnxruntime and
cv2. Here each command is one :class:`LazyCommand` row (name, ``module:attribute``, short
help); ``--help`` lists the rows without importing anything, and ``markerflow <cmd> ...``
imports that one command's module. tests/services/cli/test_startup.py checks that each
row's help is the command's own.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import typer
from typer.core import TyperCommand, TyperGroup
from typer.main import get_command_from_info, get_group_from_info
from typer.models import CommandInfo, TyperInfo


@dataclass(frozen=True)
class LazyCommand:
    """One command of the group. ``target`` is ``module:attribute``: a command function
    (``kind`` "command"), or a :class:`typer.Typer` or a function returning one ("group")."""

    name: str
    target: str
    help: str
    kind: Literal["command", "group"] = "command"

    def load(self) -> Any:
        module, _, attr = self.target.partition(":")
        obj = getattr(importlib.import_module(module), attr)
        if self.kind == "group" and not isinstance(obj, typer.Typer):
            obj = obj()  # a factory that assembles the group from several modules
        return obj


class _Placeholder(TyperCommand):
    """What ``--help`` lists for a command not imported yet: its name and short help."""

    def __init__(self, entry: LazyCommand) -> None:
        super().__init__(entry.name, help=entry.help, short_help=entry.help)
        self.entry = entry


class LazyGroup(TyperGroup):
    """A TyperGroup that also holds the rows of :attr:`lazy`, imported on first use."""

    lazy: ClassVar[Sequence[LazyCommand]] = ()

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._listing = False
        for entry in self.lazy:
            self.commands.setdefault(entry.name, _Placeholder(entry))

    def format_help(self, ctx: typer.Context, formatter: Any) -> None:
        # Listing the commands needs only their short help: keep the placeholders.
        self._listing = True
        try:
            super().format_help(ctx, formatter)
        finally:
            self._listing = False

    def get_command(self, ctx: typer.Context, cmd_name: str) -> TyperCommand | TyperGroup | None:
        cmd = self.commands.get(cmd_name)
        if isinstance(cmd, _Placeholder) and not self._listing:
            cmd = self.load(cmd.entry)
            self.commands[cmd_name] = cmd
        return cmd

    def load(self, entry: LazyCommand) -> TyperCommand | TyperGroup:
        """The click command of one row, as ``app.command``/``app.add_typer`` would build it."""
        obj = entry.load()
        mode = self.rich_markup_mode
        if entry.kind == "group":
            info = TyperInfo(obj, name=entry.name)
            return get_group_from_info(
                info,
                pretty_exceptions_short=True,
                rich_markup_mode=mode,
                suggest_commands=self.suggest_commands,
            )
        info = CommandInfo(name=entry.name, callback=obj)
        return get_command_from_info(info, pretty_exceptions_short=True, rich_markup_mode=mode)
