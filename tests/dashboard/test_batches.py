"""Batches in Chromium: queue one through the form, follow its progress, reach its runs."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from pipeline.synthetic.sessions import SyntheticSession
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    PROCESS_TIMEOUT_S,
    UI_TIMEOUT_MS,
    field_error,
    script_errors,
    sign_in,
    upload_session_via_api,
)

pytestmark = pytest.mark.browser


def test_batches_show_progress_and_link_to_their_runs(
    page: Any, stack: Stack, synthetic_session: SyntheticSession, artifacts_dir: Path
) -> None:
    trials = upload_session_via_api(stack, synthetic_session)
    with stack.api() as api:
        session_id = api.get(f"/trials/{trials['static']}").json()["session_id"]
    sign_in(page, stack)
    page.goto("/batches")
    page.fill("#batch-sessions", f"{session_id}, x")
    page.click("#batch-form button[type=submit]")
    assert "Not a session id: x" in field_error(page, "#batch-sessions")
    page.fill("#batch-sessions", str(session_id))
    page.fill("#batch-cutoff", "8")
    page.click("#batch-form button[type=submit]")
    row = page.locator("#batches tr[data-batch-id]").first
    row.wait_for(timeout=UI_TIMEOUT_MS)
    assert "of 2" in row.inner_text()
    row.locator("a").first.click()
    page.wait_for_url(re.compile(r"/batches/\d+$"))
    page.wait_for_selector(
        "#batch-runs tr[data-run-id][data-status=done] + tr[data-run-id][data-status=done]",
        timeout=PROCESS_TIMEOUT_S * 1000,
    )
    links = page.locator("#batch-runs a[href^='/trials/']").evaluate_all(
        "els => els.map(e => e.getAttribute('href'))"
    )
    assert {f"/trials/{trials['static']}", f"/trials/{trials['squat']}"} <= set(links)
    assert "2 done of 2" in page.inner_text("main")
    page.screenshot(path=artifacts_dir / "11-batch.png")
    assert not script_errors(page), script_errors(page)
