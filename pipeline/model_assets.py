"""Registry failures as pipeline errors: a missing or unknown model fails the step that needs it."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from models.registry import RegistryError
from pipeline.errors import ModelAssetError


@contextlib.contextmanager
def registry_errors() -> Iterator[None]:
    """Re-raise the registry's errors as ModelAssetError (a PipelineError), same message.

    Also a decorator: ``@registry_errors()`` on a function that looks models up.
    """
    try:
        yield
    except RegistryError as exc:
        raise ModelAssetError(str(exc)) from exc
