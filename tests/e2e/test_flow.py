"""A synthetic two-camera video session through the whole service, over real HTTP."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.e2e.conftest import E2EStack, full_flow

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_redis_postgres_stack_processes_a_video_session(
    pg_stack: E2EStack, video_session: Path, tmp_path: Path
) -> None:
    errors = full_flow(pg_stack, video_session, tmp_path)
    print("pg+redis squat joint-angle errors:", errors)


def test_embedded_serve_processes_a_video_session(
    embedded_stack: E2EStack, video_session: Path, tmp_path: Path
) -> None:
    errors = full_flow(embedded_stack, video_session, tmp_path)
    print("embedded squat joint-angle errors:", errors)
