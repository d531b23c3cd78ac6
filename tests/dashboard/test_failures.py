"""Failure paths in Chromium: input refused before sending, API errors shown at the field,
a refused token, and a failed run retried from the step that failed."""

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
    fill_upload_form,
    script_errors,
    sign_in,
    trial_videos,
    upload_session_via_api,
    wait_run_status,
)

pytestmark = pytest.mark.browser


def test_bad_input_is_refused_before_sending_and_api_errors_show_at_the_field(
    page: Any,
    stack: Stack,
    synthetic_session: SyntheticSession,
    artifacts_dir: Path,
    tmp_path: Path,
) -> None:
    sign_in(page, stack)
    with stack.api() as api:
        subjects_before = api.get("/subjects").json()["count"]

    videos = trial_videos(synthetic_session)
    corrupt = tmp_path / "cam0.mp4"
    corrupt.write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 64)
    videos["static"]["cam0"] = corrupt
    fill_upload_form(page, synthetic_session, videos)

    # Our own checks: out of range, missing video; nothing is sent.
    page.fill("#subject-height", "3.5")
    page.locator("[data-trial-row]").nth(1).locator("input[data-camera=cam1]").set_input_files([])
    page.click("#submit-session")
    assert "between 0.5 and 2.5" in field_error(page, "#subject-height")
    missing = page.locator("[data-trial-row]").nth(1).locator("input[data-camera=cam1]")
    assert "Choose a video" in field_error(page, f"#{missing.get_attribute('id')}")
    assert "Nothing was sent" in page.inner_text("#form-error")
    with stack.api() as api:
        assert api.get("/subjects").json()["count"] == subjects_before

    # Fixed, except the corrupt video: the API refuses it, and says so next to that input.
    page.fill("#subject-height", "1.80")
    missing.set_input_files(str(videos["squat"]["cam1"]))
    page.click("#submit-session")
    bad = page.locator("[data-trial-row]").nth(0).locator("input[data-camera=cam0]")
    bad_error = page.locator(f"#{bad.get_attribute('id')}-error")
    bad_error.wait_for(state="visible", timeout=120_000)
    assert "cam0.mp4" in bad_error.inner_text()
    assert bad.get_attribute("aria-invalid") == "true"
    page.wait_for_selector("#form-error:has-text('submit again')", timeout=UI_TIMEOUT_MS)
    assert re.search(r"/sessions/new$", page.url)
    bad.scroll_into_view_if_needed()
    page.screenshot(path=artifacts_dir / "09-corrupt-upload.png")
    assert not script_errors(page), script_errors(page)


def test_failed_run_shows_its_step_and_retries_from_it(
    page: Any, stack: Stack, synthetic_session: SyntheticSession, artifacts_dir: Path
) -> None:
    trials = upload_session_via_api(stack, synthetic_session)
    # The dynamic trial alone: its IK fails, as the static trial has no scaled model yet.
    with stack.api() as api:
        run_id = api.post(f"/trials/{trials['squat']}/process").json()["id"]
    failed = wait_run_status(stack, run_id, {"failed", "done"})
    assert failed["status"] == "failed"

    sign_in(page, stack)
    page.goto(f"/trials/{trials['squat']}")
    failure = page.locator(f"tr[data-failed-run='{run_id}']")
    failure.wait_for(timeout=UI_TIMEOUT_MS)
    assert "Step “ik” failed" in failure.inner_text()
    assert "static" in failure.locator(".failure-message").inner_text()
    retry = failure.locator("button.retry")
    assert retry.inner_text() == "Retry from ik"
    page.wait_for_selector("canvas.viewer-canvas", timeout=UI_TIMEOUT_MS)  # its keypoints exist
    page.screenshot(path=artifacts_dir / "10-failed-run.png")

    # Process the static trial, then retry the failed run from its IK step.
    with stack.api() as api:
        static_run = api.post(f"/trials/{trials['static']}/process").json()["id"]
    assert wait_run_status(stack, static_run, {"done", "failed"})["status"] == "done"
    done_before = {s["name"]: s["updated_at"] for s in failed["steps"] if s["status"] == "done"}
    assert "triangulation" in done_before and "ik" not in done_before
    retry.click()
    page.wait_for_selector(
        f"#runs tr[data-run-id='{run_id}'][data-status=done]", timeout=PROCESS_TIMEOUT_S * 1000
    )
    done = wait_run_status(stack, run_id, {"done"})
    # Resumed at IK: the steps done before the failure were not run again.
    after = {s["name"]: s["updated_at"] for s in done["steps"]}
    assert all(after[name] == stamp for name, stamp in done_before.items()), (done_before, after)
    page.wait_for_selector("#angles svg.plot path.trace", timeout=UI_TIMEOUT_MS)
    assert page.locator("tr[data-failed-run]").count() == 0
    assert not script_errors(page), script_errors(page)


def test_a_refused_token_is_shown_at_the_field(page: Any, stack: Stack) -> None:
    page.goto("/signin")
    page.fill("#token", "mf_not-a-real-token")
    page.click("#signin-form button[type=submit]")
    page.wait_for_selector("#token-error:has-text('invalid or revoked')")
    assert page.locator("#token").get_attribute("aria-invalid") == "true"
    assert page.evaluate("sessionStorage.getItem('markerflow.token')") is None
    assert re.search(r"/signin$", page.url)
