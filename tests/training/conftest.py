"""A tiny training dataset built once per test session (in-process, a few seconds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from training.dataset import DatasetConfig, build

TINY = DatasetConfig(
    n_subjects=10,
    library_clips_per_motion=1,
    library_motions=("walk", "squat", "supine", "static"),
    procedural_clips=6,
    procedural_duration_s=2.0,
    workers=1,
)


@pytest.fixture(scope="session")
def tiny_config() -> DatasetConfig:
    return TINY


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tiny-data")
    build(TINY, out)
    return out
