"""Removing a deleted session's or trial's files from the store, after the commit."""

from __future__ import annotations

import logging
import shutil

from services.storage import ArtifactStore, StorageError

log = logging.getLogger(__name__)


def session_prefix(session_id: int) -> str:
    """`sessions/{id}`: the parent of every `trial_prefix` of the session."""
    return f"sessions/{int(session_id)}"


def delete_prefix(store: ArtifactStore, prefix: str) -> None:
    """Delete every object under `prefix` (a directory in the local store). Best effort:
    the rows are already gone, so a failure is logged rather than answered."""
    try:
        path = store.path_for(prefix)
        if path.is_dir():
            shutil.rmtree(path)
    except (OSError, StorageError) as exc:
        log.error("could not delete stored files under %s: %s", prefix, exc)
