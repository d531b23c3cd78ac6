"""How far to trust a run, in Chromium: a 4-camera keypoint session in which one camera was
turned 3 deg after calibration. The trial page names that camera at the top, with what to do,
and shades every joint angle with its stated 1-sigma."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from pipeline.synthetic.faults import Faults, write_fault_session
from pipeline.synthetic.seeds import UNCERTAINTY_BENCH_SEED
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    UI_TIMEOUT_MS,
    process_keypoint_session,
    script_errors,
    sign_in,
    wait_run_status,
)

pytestmark = pytest.mark.browser


def test_a_moved_camera_is_named_at_the_top_of_the_trial_page(
    page: Any, stack: Stack, artifacts_dir: Path, tmp_path: Path
) -> None:
    root = write_fault_session(
        tmp_path / "moved",
        Faults(pan_deg={"cam3": 3.0}),
        seed=UNCERTAINTY_BENCH_SEED + 500,
        n_cameras=4,
        motions=("walk",),
        duration_s=2.0,
        static_frames=150,
    )
    trial_id, run_id = process_keypoint_session(stack, root, {"sync": {"method": "none"}})["walk"]
    run = wait_run_status(stack, run_id, {"done", "failed"})
    assert run["status"] == "done", run
    sign_in(page, stack)
    page.goto(f"/trials/{trial_id}")
    page.wait_for_selector("#trust[data-flagged=true]", timeout=UI_TIMEOUT_MS)
    flag = page.locator("#trust li[data-reason=camera][data-camera=cam3]")
    assert flag.count() == 1
    assert "selection.cameras" in flag.inner_text() and "cam3 stands out" in flag.inner_text()
    page.wait_for_selector("#angles path.band", timeout=UI_TIMEOUT_MS)
    bands = page.locator("#angles path.band").evaluate_all(
        "els => els.map(e => e.getAttribute('d'))"
    )
    assert len(bands) >= 10 and all(d and d.count("Z") >= 1 for d in bands)
    # Each DOF's badge gives the 1-sigma the API states for it.
    stated = run["trust"]["dofs"]
    badge = page.locator("#angles .dof-badge[data-dof=knee_angle_r]")
    assert float(badge.get_attribute("data-sigma")) == pytest.approx(
        stated["knee_angle_r"]["sigma_deg"], abs=1e-3
    )
    page.screenshot(path=artifacts_dir / "trust-flagged.png", full_page=True)
    assert not script_errors(page), script_errors(page)
