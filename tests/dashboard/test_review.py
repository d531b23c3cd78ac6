"""The dashboard in Chromium against the real stack: sign in, upload a synthetic session
through the form, watch it finish, review a trial (3D, plots, scrubbing), compare two runs,
download files and the zip."""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path
from typing import Any

import pytest

from pipeline.stage_configs import DEFAULT_ENHANCER
from pipeline.synthetic.sessions import SyntheticSession
from tests.c3d_reader import read_back
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    PROCESS_TIMEOUT_S,
    UI_TIMEOUT_MS,
    distinct_colors,
    fill_upload_form,
    run_failures,
    script_errors,
    session_row_status,
    trial_videos,
    wait_until,
)

pytestmark = pytest.mark.browser


def test_upload_process_review_compare_download(
    page: Any, stack: Stack, synthetic_session: SyntheticSession, artifacts_dir: Path
) -> None:
    # 1) sign in
    page.goto("/")
    page.wait_for_url(re.compile(r"/signin"))
    page.screenshot(path=artifacts_dir / "01-signin.png")
    page.fill("#token", stack.token)
    page.click("#signin-form button[type=submit]")
    page.wait_for_url(re.compile(r"/sessions$"))
    assert page.inner_text("[data-testid=me]") == "browser@example.org"

    # 2) upload a synthetic session through the form
    fill_upload_form(page, synthetic_session, trial_videos(synthetic_session))
    page.screenshot(path=artifacts_dir / "02-upload-form.png", full_page=True)
    page.click("#submit-session")
    page.wait_for_url(re.compile(r"/sessions\?new=\d+$"), timeout=120_000)
    session_id = int(page.url.rsplit("=", 1)[1])

    # 3) wait for it to finish in the live list (no reload: the page polls)
    def finished() -> str | None:
        status = session_row_status(page, session_id)
        return status if status in ("done", "failed") else None

    status = wait_until(finished, PROCESS_TIMEOUT_S, f"session {session_id} to finish", stack)
    page.screenshot(path=artifacts_dir / "03-sessions-done.png")
    assert status == "done", run_failures(stack, session_id)
    row = page.locator(f"#sessions tr[data-session-id='{session_id}']")
    assert row.locator("[data-role=trial-count]").inner_text() == "2"
    assert "S01 squat" in row.inner_text()
    page.fill("#session-filter", "nobody-has-this-name")
    assert row.count() == 0 and "No session matches" in page.inner_text("#sessions-table")
    page.fill("#session-filter", "s01")
    page.select_option("#status-filter", "done")
    assert row.count() == 1

    # 4) open the trial: the 3D view drew something, the plots have traces
    row.locator("a.chip", has_text="squat").click()
    page.wait_for_url(re.compile(r"/trials/\d+$"))
    trial_id = int(page.url.rsplit("/", 1)[1])
    page.wait_for_selector("canvas.viewer-canvas", timeout=UI_TIMEOUT_MS)
    page.wait_for_selector("#angles svg.plot path.trace", timeout=UI_TIMEOUT_MS)
    page.wait_for_timeout(300)  # let the first frame reach the screen
    canvas_png = page.locator("canvas.viewer-canvas").screenshot()
    (artifacts_dir / "04-canvas.png").write_bytes(canvas_png)
    n_colors, gray_std = distinct_colors(canvas_png)
    assert n_colors > 20 and gray_std > 2.0, (n_colors, gray_std)
    traces = page.locator("#angles path.trace")
    drawn = [d for d in traces.evaluate_all("els => els.map(e => e.getAttribute('d'))") if d]
    assert len(drawn) >= 10 and all(d.count("L") > 50 for d in drawn[:10])
    groups = page.locator("#angles .angle-group").evaluate_all(
        "els => els.map(e => e.dataset.group)"
    )
    assert {"pelvis", "hips", "knees", "ankles"} <= set(groups), groups
    assert page.locator("#angles figcaption", has_text="(°)").count() > 5
    assert page.locator("#sync-table tr[data-camera]").count() == 2
    # how far to trust it: a verdict at the top, a 1-sigma band and a badge per DOF
    page.wait_for_selector("#trust[data-flagged]", timeout=UI_TIMEOUT_MS)
    assert page.locator("#trust").get_attribute("data-flagged") in ("true", "false")
    assert page.locator("#angles path.band").count() >= 10
    badges = page.locator("#angles .dof-badge").all_inner_texts()
    assert len(badges) >= 10 and all("±" in b and b.endswith("°") for b in badges), badges
    page.screenshot(path=artifacts_dir / "05-trial.png", full_page=True)

    # 5) scrub: the frame counter and the cursor move
    counter = page.locator("#frame-counter")
    assert counter.inner_text().startswith("Frame 1 /")
    page.locator("#scrub").scroll_into_view_if_needed()  # below the trust card at 1280x800
    box = page.locator("#scrub").bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.7, box["y"] + box["height"] / 2)
    frame_after_scrub = counter.inner_text()
    assert not frame_after_scrub.startswith("Frame 1 /"), frame_after_scrub
    page.click("#play")
    page.wait_for_timeout(700)
    page.click("#play")
    assert counter.inner_text() != frame_after_scrub
    cursor_x = page.locator("#angles line.cursor").first.get_attribute("x1")
    assert float(cursor_x) > 0
    page.locator("canvas.viewer-canvas").screenshot(path=artifacts_dir / "06-canvas-scrubbed.png")

    # 6) process the trial again with another filter cutoff, then compare the two runs
    page.fill("#rerun-cutoff", "4")
    page.click("#process-again")
    page.wait_for_selector("#runs tbody tr[data-run-id]:nth-child(2)", timeout=UI_TIMEOUT_MS)
    runs = page.locator("#runs tr[data-run-id]")
    assert runs.count() == 2

    def both_done() -> bool:
        statuses = runs.evaluate_all("els => els.map(e => e.dataset.status)")
        if "failed" in statuses:
            pytest.fail(f"a run failed: {run_failures(stack, session_id)}")
        return statuses == ["done", "done"]

    wait_until(both_done, PROCESS_TIMEOUT_S, "the second run", stack)
    # each run shows the enhancer that ran, which its enhancer.model 'auto' resolved to
    enhancers = page.locator("#runs td[data-role=enhancer]").all_inner_texts()
    assert enhancers == [DEFAULT_ENHANCER] * 2, enhancers
    for box_ in page.locator("input[data-compare-run]").all():
        box_.check()
    page.click("#compare-runs")
    page.wait_for_selector("#rms-table tr[data-dof]", timeout=UI_TIMEOUT_MS)
    rms = page.locator("#rms-table td[data-role=rms]").all_inner_texts()
    values = [float(text.split()[0]) for text in rms]
    assert values and max(values) > 0.01, rms  # 4 Hz vs 12 Hz must differ somewhere
    assert page.locator("#angles path.trace.dashed").count() >= 10
    # the two runs' skeletons, overlaid: the second in its own colour
    both = "() => window.__skeleton?.roles().length === 2 && window.__skeleton.loaded('b')"
    page.wait_for_function(both, timeout=UI_TIMEOUT_MS)
    ids = sorted(int(i) for i in runs.evaluate_all("els => els.map(e => e.dataset.runId)"))
    assert page.evaluate("() => ['a', 'b'].map((r) => window.__skeleton.runId(r))") == ids
    assert page.evaluate("() => window.__skeleton.meshCount('b')") > 0
    page.screenshot(path=artifacts_dir / "07-compare.png", full_page=True)

    # 7) downloads: a TRC from the panel, and the session zip
    with page.expect_download() as download_info:
        page.click("button[data-download=markers_trc]")
    trc = Path(download_info.value.path()).read_text()
    assert trc.startswith("PathFileType") and "r_knee_study" in trc
    with page.expect_download() as download_info:
        page.click("button[data-download=markers_c3d]")
    labels, rate, *_ = read_back(Path(download_info.value.path()))
    assert "r_knee_study" in labels and rate > 0  # read by the `c3d` package, not ezc3d
    with page.expect_download() as download_info:
        page.click("#session-zip")
    zip_path = artifacts_dir / "session.zip"
    download_info.value.save_as(zip_path)
    names = zipfile.ZipFile(io.BytesIO(zip_path.read_bytes())).namelist()
    for expected in (
        "MarkerData/squat.trc",
        "OpenSimData/Kinematics/squat.mot",
        "OpenSimData/Model/static_scaled.osim",
        "Reports/squat_report.json",
        "manifest.json",
    ):
        assert expected in names, names

    # the session's page lists both trials as done
    page.goto(f"/sessions/{session_id}")
    page.wait_for_selector("#trials tr[data-status=done] + tr[data-status=done]")

    # usable on a tablet: the same trial at 820x1180, portrait
    page.set_viewport_size({"width": 820, "height": 1180})
    page.goto(f"/trials/{trial_id}")
    page.wait_for_selector("#angles svg.plot path.trace", timeout=UI_TIMEOUT_MS)
    assert page.evaluate("document.documentElement.scrollWidth") <= 820
    page.screenshot(path=artifacts_dir / "08-trial-tablet.png")
    assert not script_errors(page), script_errors(page)
