"""`markerflow batch reprocess` over real HTTP: 10 keypoint trials run twice."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline.camera import cameras_to_dict
from services.cli.batch_cmd import batch_app
from tests.e2e.conftest import RUN_TIMEOUT_S, E2EStack
from tests.services.worker import scene

pytestmark = [pytest.mark.integration, pytest.mark.slow]

DURATION_S = 2.0
DYNAMIC = ("squat", "walk", "sit_to_stand")
N_TRIALS = 10
FIRST_CUTOFF_HZ = 12.0
SECOND_CUTOFF_HZ = 6.0


def test_batch_reprocess_keeps_both_runs_of_every_trial(pg_stack: E2EStack, tmp_path: Path) -> None:
    _, token = pg_stack.user()
    cams = scene.cameras()
    subject = scene.trial("static").subject
    with pg_stack.client(token) as api:
        subj = api.create_subject("batch", subject.height_m, subject.mass_kg)
        session = api.create_session(subj["id"], cameras_to_dict(cams))
        motions = ["static"] + [DYNAMIC[i % len(DYNAMIC)] for i in range(N_TRIALS - 1)]
        trial_ids = []
        for i, motion in enumerate(motions):
            kind = "static" if motion == "static" else "dynamic"
            trial = api.create_trial(session["id"], f"{motion}_{i}", kind)
            for cam in cams:
                npz = scene.keypoint_npz(motion, DURATION_S, cam, tmp_path / f"{i}_{cam.name}.npz")
                assert api.upload(trial["id"], cam.name, npz)["kind"] == "keypoints"
            trial_ids.append(trial["id"])

        first = api.process_session(session["id"], cutoff_hz=FIRST_CUTOFF_HZ)
        runs = api.wait_runs([r["id"] for r in first], timeout_s=RUN_TIMEOUT_S)
        assert [r["status"] for r in runs] == ["done"] * N_TRIALS, pg_stack.logs()

        result = CliRunner().invoke(
            batch_app,
            [
                "reprocess",
                "--session", str(session["id"]),
                "--cutoff-hz", str(SECOND_CUTOFF_HZ),
                "--token", token,
                "--url", pg_stack.base_url,
            ],
        )  # fmt: skip
        assert result.exit_code == 0, result.output
        match = re.search(r"batch (\d+): 10 run\(s\)", result.output)
        assert match, result.output
        batch_id = int(match.group(1))

        deadline = time.monotonic() + RUN_TIMEOUT_S
        batch = api.batch(batch_id)
        while batch["counts"]["done"] + batch["counts"]["failed"] < N_TRIALS:
            assert time.monotonic() < deadline, (batch, pg_stack.logs())
            time.sleep(1.0)
            batch = api.batch(batch_id)
        assert batch["run_count"] == N_TRIALS and batch["counts"]["done"] == N_TRIALS, batch

        for trial_id in trial_ids:
            trial_runs = api.trial_runs(trial_id)
            assert len(trial_runs) == 2
            assert {r["status"] for r in trial_runs} == {"done"}
            cutoffs = sorted(r["settings"]["filter"]["cutoff_hz"] for r in trial_runs)
            assert cutoffs == [SECOND_CUTOFF_HZ, FIRST_CUTOFF_HZ]
            assert {r["batch_id"] for r in trial_runs} == {None, batch_id}
            current = api.trial(trial_id)["current_run_id"]
            assert current == next(r["id"] for r in trial_runs if r["batch_id"] == batch_id)

    show = CliRunner().invoke(
        batch_app, ["show", str(batch_id), "--token", token, "--url", pg_stack.base_url]
    )
    assert show.exit_code == 0, show.output
    assert "done 10" in show.output
