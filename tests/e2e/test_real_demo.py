"""Acceptance: Pose2Sim's real Demo_SinglePerson through `markerflow serve` over HTTP.

The sample `markerflow sample pose2sim-demo` builds (four 1080x1920 portrait videos of 100
frames at 60 fps, the Qualisys calibration converted, 70 kg, no height, no static trial) is
uploaded, processed by the embedded worker with the real pose model (BlazePose, `auto`), and
the joint angles it returns are checked for physical sense: there is no ground truth.
"""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from models.registry import load_registry
from pipeline.io.mot import read_mot
from pipeline.report import read_report
from services.cli.sample_cmd import DEMO_ENTRY, build_pose2sim_demo
from services.processes import LoggedProcess, free_port
from services.settings import Settings
from tests.e2e.conftest import (
    EXTRA_ENV,
    ROOT,
    E2EStack,
    _healthy,
    markerflow_cmd,
    wait_for,
)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:The ``noload`` loader strategy"),
]

#: BlazePose on 4 x 100 frames of 1080x1920 takes ~100 s on one core; IK and scaling ~1 min.
RUN_TIMEOUT_S = 900.0
FRAMES = 100
#: The demo's subject balances on one leg and swings the other: each knee's flexion stays in
#: a human range (OpenSim: 0 straight, positive bent, no hyperextension past 10), moves by far
#: more than noise, and the swinging knee bends past 45 (measured here: right 10-82, left
#: 29-66).
KNEE_RANGE_DEG = (-10.0, 140.0)
MIN_KNEE_MOTION_DEG = 20.0
MIN_PEAK_FLEXION_DEG = 45.0
HEIGHT_RANGE_M = (1.5, 2.0)
MAX_MARKER_RMS_MM = 40.0


@pytest.fixture(scope="module")
def demo_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    entry = load_registry().get(DEMO_ENTRY)
    if not entry.installed():
        pytest.skip(
            f"the {DEMO_ENTRY} sample is not installed: run `markerflow models fetch` "
            "(offline: `markerflow models fetch --wheel PATH/pose2sim-0.10.49-py3-none-any.whl`)"
        )
    out = tmp_path_factory.mktemp("demo") / "session"
    build_pose2sim_demo(entry, out)
    return out


@pytest.fixture(scope="module")
def real_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[E2EStack]:
    """`markerflow serve` with the real pose model and room for the demo's videos."""
    tmp = tmp_path_factory.mktemp("real_stack")
    data = tmp / "data"
    env = {
        **os.environ,
        **EXTRA_ENV,
        "MARKERFLOW_DATA_DIR": str(data),
        "MARKERFLOW_DEFAULT_POSE": "auto",
        "MARKERFLOW_MAX_UPLOAD_BYTES": str(50_000_000),
    }
    for var in ("MARKERFLOW_REDIS_URL", "MARKERFLOW_DATABASE_URL", "MARKERFLOW_ARTIFACTS_DIR"):
        env.pop(var, None)
    port = free_port()
    serve = LoggedProcess(
        [*markerflow_cmd(), "serve", "--port", str(port)], env, tmp / "serve.log", cwd=ROOT
    )
    settings = Settings(
        data_dir=data, environment="test", secret_key=EXTRA_ENV["MARKERFLOW_SECRET_KEY"]
    )
    stack = E2EStack(f"http://127.0.0.1:{port}", settings.database_url, settings, tmp, [serve])
    try:
        wait_for(lambda: _healthy(stack.base_url), 90, "markerflow serve", serve.log_path)
        yield stack
    finally:
        serve.stop(signal.SIGINT, grace_s=40.0)


def test_the_real_demo_through_the_api(
    real_stack: E2EStack, demo_session: Path, tmp_path: Path
) -> None:
    doc = json.loads((demo_session / "session.json").read_text())
    assert doc["subject"]["height_m"] == "auto"
    _, token = real_stack.user()
    with real_stack.client(token) as api:
        subject = api.create_subject("pose2sim-demo", None, doc["subject"]["mass_kg"])
        assert subject["height_m"] is None
        calibration = json.loads((demo_session / doc["calibration"]).read_text())
        session = api.create_session(subject["id"], calibration)
        (t,) = doc["trials"]
        trial = api.create_trial(session["id"], t["name"], t["kind"])
        for cam, rel in t["videos"].items():
            up = api.upload(trial["id"], cam, demo_session / rel)
            # Portrait, 1080 or 1088 wide (cam03 and cam04 are padded to 16 px).
            assert up["kind"] == "video" and up["height"] == 1920 > up["width"], up
        (queued,) = api.process_session(session["id"])
        run = api.wait_run(queued["id"], timeout_s=RUN_TIMEOUT_S, poll_s=2.0)
        assert run["status"] == "done", (run, real_stack.logs())
        files = api.download_run(run["id"], tmp_path / "demo")
        # What the dashboard's video overlay draws: every camera's keypoints, in pixels of
        # its portrait frame, offset by the sync.
        served = api.request("GET", f"/runs/{run['id']}/keypoints-2d").json()["cameras"]
        (real_stack.tmp / "token.txt").write_text(token)  # for a look at the dashboard

    report = read_report(files["report_json"])
    assert set(report.steps.pose) == set(t["videos"])
    for pose in report.steps.pose.values():
        assert pose.frames == FRAMES and pose.layout == "blazepose-33"
        assert pose.source.startswith("blazepose") and "SmallToe" in pose.source
        assert "derived" in pose.source
    height = report.step("enhancement")["subject_height"]
    assert height["source"] == "estimated"
    assert HEIGHT_RANGE_M[0] <= height["height_m"] <= HEIGHT_RANGE_M[1], height
    assert report.steps.scaling and report.steps.scaling.scaled_on["kind"] == "dynamic"
    assert report.service and report.service.run_id == run["id"]

    assert report.steps.triangulation and report.steps.ik
    first = report.steps.triangulation.first_frame
    assert [c["camera"] for c in served] == list(t["videos"])
    for cam in served:
        assert cam["first_frame"] == first[cam["camera"]] and len(cam["keypoints"]) == FRAMES
        uv = np.array(
            [[np.nan if x is None else x for x in k[:2]] for f in cam["keypoints"] for k in f]
        )
        seen = uv[np.isfinite(uv).all(axis=1)]
        assert len(seen) > 0.9 * len(uv), cam["camera"]
        assert (seen >= -50).all() and (seen[:, 0] < 1138).all() and (seen[:, 1] < 1970).all()

    mot = read_mot(files["kinematics_mot"])
    assert np.isfinite(mot.values).all()
    assert mot.values.shape[0] == report.steps.ik.frames
    assert mot.values.shape[0] >= 0.9 * FRAMES
    peaks = []
    for side in ("r", "l"):
        knee = mot.values[:, mot.names.index(f"knee_angle_{side}")]
        print(f"knee_angle_{side}: {knee.min():.1f} to {knee.max():.1f} deg")
        assert KNEE_RANGE_DEG[0] <= knee.min() and knee.max() <= KNEE_RANGE_DEG[1], (side, knee)
        assert np.ptp(knee) > MIN_KNEE_MOTION_DEG, (side, np.ptp(knee))
        peaks.append(knee.max())
    assert max(peaks) > MIN_PEAK_FLEXION_DEG, peaks
    # The IK fits the enhanced markers to within a few cm (here ~21 mm mean).
    assert report.steps.ik.marker_rms_mm.mean < MAX_MARKER_RMS_MM
