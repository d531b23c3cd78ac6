"""One clear line per error, unless --debug asks for the traceback."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import typer
from rich.console import Console

from models.registry import RegistryError
from pipeline.errors import PipelineError

DEBUG = False
P = ParamSpec("P")
R = TypeVar("R")
stderr = Console(stderr=True)


def friendly(func: Callable[P, R]) -> Callable[P, R]:
    """Turn PipelineError, RegistryError and OSError into `error: ...` and exit code 1."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except (PipelineError, RegistryError, OSError) as exc:
            if DEBUG:
                raise
            stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(code=1) from None

    return wrapper
