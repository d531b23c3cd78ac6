"""The dynamics card of the trial page, in Chromium: a 4-camera keypoint session whose dynamic
trial stands still for 2 s, processed with the dynamics step on (a short Moco tracking solve).
The card plots both feet's vertical ground reaction force, whose sum is about body weight when
standing, and the joint moments in %BW·ht; a trial without dynamics shows no card, and a run
whose solve fails says so while its kinematics stay on the page."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pipeline.synthetic.faults import Faults, write_fault_session
from tests.dashboard.conftest import Stack
from tests.dashboard.helpers import (
    UI_TIMEOUT_MS,
    process_keypoint_session,
    script_errors,
    sign_in,
    wait_run_status,
)

pytestmark = pytest.mark.browser

#: A short solve: it converges in about a dozen iterations on the Pose2Sim model.
SETTINGS: dict[str, Any] = {
    "sync": {"method": "none"},
    "uncertainty": {"mode": "off"},
    "dynamics": {
        "mode": "torque",
        "window_start_s": 0.5,
        "window_end_s": 0.8,
        "mesh_intervals": 10,
    },
}
#: The dynamic trial's name (the writer names both trials after the "static" motion).
STAND = "stand"


@dataclass(frozen=True)
class Processed:
    stand_trial: int
    stand_run: int
    static_trial: int
    static_run: int


@pytest.fixture(scope="module")
def processed(stack: Stack, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Processed]:
    """The session, processed with dynamics on, both runs done."""
    # One dynamic trial of the "static" motion (standing, 2 s) and a static trial of it (the
    # writer gives both one keypoint file per camera: the 2 s of standing).
    root = write_fault_session(
        tmp_path_factory.mktemp("dynamics") / "stand",
        Faults(),
        n_cameras=4,
        motions=("static",),
        static_frames=120,
    )
    ids = process_keypoint_session(stack, root, SETTINGS, names={"dynamic": STAND})
    for _, run_id in ids.values():
        run = wait_run_status(stack, run_id, {"done", "failed"})
        assert run["status"] == "done", run
    yield Processed(*ids[STAND], *ids["static"])


def _dynamics_json(stack: Stack, run_id: int) -> dict[str, Any]:
    with stack.api() as api:
        artifacts = api.get(f"/runs/{run_id}/artifacts").json()["data"]
        kinds = {a["kind"]: a["id"] for a in artifacts}
        for kind in ("grf_mot", "grf_xml", "joint_moments_sto", "inverse_dynamics_sto"):
            assert kind in kinds, sorted(kinds)
        response = api.get(f"/artifacts/{kinds['dynamics_json']}/download")
        assert response.status_code == 200, response.text
        return response.json()


def _mean_vertical_sum(doc: dict[str, Any]) -> float:
    """The artifact's own mean of the two feet's vertical GRF over the requested window."""
    series = doc["series"]
    t = np.asarray(series["times_s"])
    total = np.asarray(series["grf_pct_bw"]["r"]["y"]) + np.asarray(series["grf_pct_bw"]["l"]["y"])
    start, end = doc["window_s"]
    inside = (t >= start - 1e-9) & (t <= end + 1e-9)
    return float(np.mean(total[inside]))


def test_the_dynamics_card_plots_grf_and_moments_of_a_standing_trial(
    page: Any, stack: Stack, processed: Processed, artifacts_dir: Path
) -> None:
    doc = _dynamics_json(stack, processed.stand_run)
    assert doc["success"] is True
    expected_sum = _mean_vertical_sum(doc)

    sign_in(page, stack)
    page.goto(f"/trials/{processed.stand_trial}")
    card = page.locator("#dynamics-card")
    grf_trace = "#dynamics-card [data-plot=grf_vertical] path.trace"
    page.wait_for_selector(grf_trace, timeout=UI_TIMEOUT_MS)
    vertical = card.locator("[data-plot=grf_vertical]")
    labels = vertical.locator("path.trace").evaluate_all(
        "els => els.map(e => [e.dataset.label, (e.getAttribute('d') || '').split('L').length])"
    )
    by_label = dict(labels)
    assert {"right", "left", "sum"} <= set(by_label), labels
    # Each foot's path has a point per sample of the window (no gaps).
    assert by_label["right"] >= 5 and by_label["left"] >= 5, labels
    assert "%BW" in vertical.locator("figcaption").inner_text()
    shown_sum = float(vertical.get_attribute("data-mean-sum-pct-bw"))
    assert shown_sum == pytest.approx(expected_sum, abs=0.05)
    assert shown_sum == pytest.approx(100.0, abs=15.0)  # standing: the feet carry the body
    # Fore-aft and medio-lateral are plotted too.
    for plot in ("grf_fore_aft", "grf_medio_lateral"):
        assert card.locator(f"[data-plot={plot}] path.trace").count() >= 2, plot

    moments = card.locator("[data-plot^=moment_]")
    assert moments.count() >= 3  # hip flexion, knee, ankle
    knee = card.locator("[data-plot=moment_knee_angle]")
    assert "%BW·ht" in knee.locator("figcaption").inner_text()
    knee_traces = knee.locator("path.trace").evaluate_all(
        "els => els.map(e => [e.dataset.label, e.classList.contains('dashed')])"
    )
    assert ["r · tracking", False] in knee_traces and ["r · ID", True] in knee_traces, knee_traces

    solve = card.locator("#dynamics-solve")
    text = solve.inner_text()
    assert doc["status"] in text and f"{doc['iterations']} iterations" in text, text
    assert solve.get_attribute("data-success") == "true"
    peak = doc["peak_vertical_grf_pct_bw"]["r"]
    assert f"{peak:.0f}" in card.locator("#dynamics-peaks").inner_text()

    for kind in ("grf_mot", "grf_xml", "joint_moments_sto", "inverse_dynamics_sto"):
        assert page.locator(f"button[data-download={kind}]").count() == 1, kind

    # The playback clock moves the card's cursor.
    page.wait_for_selector("#scrub")
    page.evaluate(
        """(t) => {
          const scrub = document.querySelector('#scrub');
          scrub.value = String(Math.round(Number(scrub.max) * t));
          scrub.dispatchEvent(new Event('input'));
        }""",
        0.3,
    )
    cursor_t = float(vertical.locator("line.cursor").get_attribute("data-t"))
    assert 0.0 < cursor_t < 2.0
    card.scroll_into_view_if_needed()
    page.screenshot(path=artifacts_dir / "dynamics.png", full_page=True)
    assert not script_errors(page), script_errors(page)

    # The static trial does no dynamics (its run's settings have them on): no card.
    page.goto(f"/trials/{processed.static_trial}")
    page.wait_for_selector("#quality #warnings", timeout=UI_TIMEOUT_MS)
    assert page.locator("#dynamics-card").count() == 1
    assert page.locator("#dynamics-card *").count() == 0
    assert not script_errors(page), script_errors(page)


def test_a_failed_dynamics_step_is_named_and_the_kinematics_stay(
    page: Any, stack: Stack, processed: Processed, artifacts_dir: Path
) -> None:
    # One iteration cannot converge: the step fails (DynamicsError), after IK.
    settings = json.loads(json.dumps(SETTINGS))
    settings["dynamics"]["max_iterations"] = 1
    with stack.api() as api:
        queued = api.post(f"/trials/{processed.stand_trial}/process", json=settings)
    assert queued.status_code == 202, queued.text
    run = wait_run_status(stack, queued.json()["id"], {"done", "failed"})
    assert run["status"] == "failed", run
    failed = next(s for s in run["steps"] if s["status"] == "failed")
    assert failed["name"] == "dynamics", failed

    sign_in(page, stack)
    page.goto(f"/trials/{processed.stand_trial}?run={run['id']}")
    page.wait_for_selector("#dynamics-error", timeout=UI_TIMEOUT_MS)
    error = page.locator("#dynamics-error").inner_text()
    assert "dynamics step failed" in error and failed["error_message"][:40] in error, error
    assert page.locator("#dynamics-card [data-plot]").count() == 0
    # The kinematics are shown as for a done run: the joint angles and the 3D view.
    page.wait_for_selector("#angles [data-plot=knee_angle] path.trace", timeout=UI_TIMEOUT_MS)
    assert page.locator("#viewer canvas").count() == 1
    # The downloads panel is drawn after the plots: wait for it rather than race it.
    page.wait_for_selector("button[data-download=kinematics_mot]", timeout=UI_TIMEOUT_MS)
    assert page.locator("button[data-download=kinematics_mot]").count() == 1
    page.screenshot(path=artifacts_dir / "dynamics-failed.png", full_page=True)
    assert not script_errors(page), script_errors(page)
