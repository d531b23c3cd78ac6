"""End-to-end stacks over real HTTP: API and Celery worker subprocesses, real databases.

`pg_stack`: uvicorn running `services.composition:create_production_app`, a `celery worker`,
Redis db 13 (flushed first) as broker and results, a scratch PostgreSQL database.
`embedded_stack`: `markerflow serve` (SQLite database, SQLite broker) in a scratch data dir.
Both use the stub pose detector, so synthetic videos are enough.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
import uuid
import zipfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import redis

from pipeline.io.mot import read_mot
from pipeline.io.trc import read_trc
from pipeline.markers import KEYPOINTS
from pipeline.metrics import kinematic_error
from pipeline.report import read_report
from pipeline.synthetic.sessions import SessionConfig, truth_kinematics, write_session
from services.client import Client
from services.db import accounts
from services.db.engine import session_scope
from services.db.migrate import upgrade_head
from services.processes import LoggedProcess, free_port
from services.settings import Settings
from services.worker.embedded import worker_command, worker_env
from tests.c3d_reader import read_back
from tests.scratch_db import scratch_database

SECRET = "e2e-tests-secret-value-not-the-default"
REDIS_URL = "redis://127.0.0.1:6379/13"
#: Small enough for the oversize check, large enough for the synthetic videos.
MAX_UPLOAD_BYTES = 3_000_000
EXTRA_ENV = {
    "MARKERFLOW_SECRET_KEY": SECRET,
    "MARKERFLOW_ENVIRONMENT": "test",
    "MARKERFLOW_DEFAULT_POSE": "stub",
    "MARKERFLOW_MAX_UPLOAD_BYTES": str(MAX_UPLOAD_BYTES),
    "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
    "MARKERFLOW_WORKER_SQLITE_POLLING_INTERVAL_S": "0.1",
}
RUN_TIMEOUT_S = 240.0
MAX_ROT_MEAN_DEG = 8.0
ROOT = Path(__file__).resolve().parents[2]


def wait_for(check: Callable[[], bool], timeout_s: float, what: str, log: Path | None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.2)
    tail = log.read_text(errors="replace")[-4000:] if log and log.is_file() else ""
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}\n{tail}")


@dataclass
class E2EStack:
    base_url: str
    database_url: str
    settings: Settings
    tmp: Path
    procs: list[LoggedProcess]

    def user(self, *, admin: bool = False) -> tuple[int, str]:
        """A new user and its token, made in the data layer (as `markerflow users create`)."""
        with session_scope(self.database_url) as db:
            user, issued = accounts.create_user_with_token(
                db, email=f"{uuid.uuid4().hex[:12]}@example.org", is_admin=admin
            )
            return user.id, issued.plaintext

    def client(self, token: str | None) -> Client:
        return Client(self.base_url, token, timeout_s=60.0)

    def logs(self) -> str:
        return "\n".join(p.log_path.read_text(errors="replace")[-3000:] for p in self.procs)


def _healthy(url: str) -> bool:
    try:
        return httpx.get(f"{url}/api/v1/health", timeout=2.0).status_code == 200
    except httpx.HTTPError:
        return False


@pytest.fixture(scope="session")
def pg_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[E2EStack]:
    tmp = tmp_path_factory.mktemp("pg_stack")
    redis.Redis.from_url(REDIS_URL).flushdb()
    with scratch_database("postgresql", directory=tmp) as url:
        settings = Settings(
            data_dir=tmp / "data",
            database_url=url,
            redis_url=REDIS_URL,
            environment="test",
            secret_key=SECRET,
            max_upload_bytes=MAX_UPLOAD_BYTES,
        )
        settings.ensure_dirs()
        upgrade_head(url)
        env = worker_env(settings, EXTRA_ENV)
        port = free_port()
        worker = LoggedProcess(
            worker_command(concurrency=2, pidfile=settings.data_dir / "worker.pid"),
            env,
            tmp / "worker.log",
            cwd=ROOT,
        )
        api = LoggedProcess(
            [
                sys.executable,
                "-m",
                "uvicorn",
                "--factory",
                "services.composition:create_production_app",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
            ],
            env,
            tmp / "api.log",
            cwd=ROOT,
        )
        stack = E2EStack(f"http://127.0.0.1:{port}", url, settings, tmp, [worker, api])
        try:
            wait_for(lambda: _healthy(stack.base_url), 60, "the API", api.log_path)
            wait_for(
                lambda: " ready." in worker.log_path.read_text(errors="replace"),
                60,
                "the worker",
                worker.log_path,
            )
            yield stack
        finally:
            api.stop(signal.SIGINT, grace_s=30.0)
            worker.stop(signal.SIGTERM, grace_s=30.0)
            redis.Redis.from_url(REDIS_URL).flushdb()


def markerflow_cmd() -> list[str]:
    script = Path(sys.executable).with_name("markerflow")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-c", "from services.cli.main import app; app()"]


@pytest.fixture(scope="session")
def embedded_stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[E2EStack]:
    tmp = tmp_path_factory.mktemp("embedded_stack")
    data = tmp / "data"
    env = {**os.environ, **EXTRA_ENV, "MARKERFLOW_DATA_DIR": str(data)}
    for var in ("MARKERFLOW_REDIS_URL", "MARKERFLOW_DATABASE_URL", "MARKERFLOW_ARTIFACTS_DIR"):
        env.pop(var, None)
    port = free_port()
    serve = LoggedProcess(
        [*markerflow_cmd(), "serve", "--port", str(port)], env, tmp / "serve.log", cwd=ROOT
    )
    settings = Settings(data_dir=data, environment="test", secret_key=SECRET)
    stack = E2EStack(f"http://127.0.0.1:{port}", settings.database_url, settings, tmp, [serve])
    try:
        wait_for(lambda: _healthy(stack.base_url), 90, "markerflow serve", serve.log_path)
        yield stack
    finally:
        serve.stop(signal.SIGINT, grace_s=40.0)


@pytest.fixture(scope="session")
def video_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two cameras, 960x540 (640x360 is too small for the stub), 2 s static + 2 s squat."""
    root = tmp_path_factory.mktemp("video_session") / "session"
    write_session(
        root,
        SessionConfig(motions=("static", "squat"), seed=11, duration_s=2.0, resolution=(960, 540)),
    )
    return root


# -- the flow shared by the HTTP tests -------------------------------------------------------


def upload_session(api: Client, root: Path) -> tuple[int, dict[str, int]]:
    """Subject, calibrated session, trials and every camera's video, through the API."""
    doc = json.loads((root / "session.json").read_text())
    subj = doc["subject"]
    subject = api.create_subject("synthetic", subj["height_m"], subj["mass_kg"], sex=subj["sex"])
    calibration = doc["calibration"]
    if isinstance(calibration, str):
        calibration = json.loads((root / calibration).read_text())
    session = api.create_session(subject["id"], calibration)
    trials: dict[str, int] = {}
    for t in doc["trials"]:
        trial = api.create_trial(session["id"], t["name"], t["kind"])
        for cam, rel in t["videos"].items():
            up = api.upload(trial["id"], cam, root / rel)
            assert up["kind"] == "video" and up["width"] == 960, up
        trials[t["name"]] = trial["id"]
    return session["id"], trials


def find_first_frame(report: dict[str, Any], camera: str = "cam0") -> int:
    """triangulation's `first_frame[camera]`."""
    found = report.get("steps", {}).get("triangulation", {}).get("first_frame", {}).get(camera)
    assert found is not None, f"no first_frame in report steps {list(report.get('steps', {}))}"
    return int(found)


def joint_angle_error(truth_dir: Path, report: dict[str, Any], mot: Path) -> dict[str, float]:
    """kinematic_error of `mot` vs truth.mot, aligned on the report's first frame."""
    truth = truth_kinematics(truth_dir, find_first_frame(report))
    return kinematic_error(truth, read_mot(mot)).summary()


ZIP_MEMBERS = (
    "CalibrationData/calibration.json",
    "manifest.json",
    "MarkerData/squat.trc",
    "MarkerData/squat.c3d",
    "MarkerData/squat_keypoints.trc",
    "OpenSimData/Kinematics/squat.mot",
    "Reports/squat_report.json",
    "Reports/static_report.json",
)


def check_c3d_matches_trc(c3d_path: Path, trc_path: Path) -> None:
    """The run's markers.c3d, read by the `c3d` package (not ezc3d, which wrote it), holds
    markers.trc's labels, rate and seen points (within 1e-6 m), its gaps as invalid points."""
    trc = read_trc(trc_path)
    labels, rate, _, points, residuals, units = read_back(c3d_path)
    assert units == "mm" and labels == trc.names and rate == trc.rate_hz
    assert len(labels) > len(KEYPOINTS)  # the enhanced markers and the keypoints
    seen = np.isfinite(trc.positions).all(axis=2)
    np.testing.assert_array_equal(residuals >= 0, seen)
    np.testing.assert_allclose(points[seen] / 1000.0, trc.positions[seen], atol=1e-6)


def full_flow(stack: E2EStack, root: Path, out: Path) -> dict[str, float]:
    """Upload, process, wait, download and check against the truth; returns squat's errors."""
    _, token = stack.user()
    with stack.client(token) as api:
        session_id, trials = upload_session(api, root)
        queued = api.process_session(session_id)
        assert {r["trial_id"] for r in queued} == set(trials.values())
        runs = api.wait_runs([r["id"] for r in queued], timeout_s=RUN_TIMEOUT_S)
        by_trial = {r["trial_id"]: r for r in runs}
        for name, trial_id in trials.items():
            run = by_trial[trial_id]
            assert run["status"] == "done", (name, run, stack.logs())
            assert api.trial(trial_id)["status"] == "done"
        squat_run = by_trial[trials["squat"]]
        files = api.download_run(squat_run["id"], out / "squat")
        assert {"kinematics_mot", "report_json", "markers_trc", "keypoints_trc"} <= set(files)
        check_c3d_matches_trc(files["markers_c3d"], files["markers_trc"])
        report = json.loads(files["report_json"].read_text())
        assert report["status"] == "done" and report["service"]["run_id"] == squat_run["id"]
        # the API serves the same report, typed by the one schema
        assert read_report(api.run_report(squat_run["id"])) == read_report(report)
        errors = joint_angle_error(root / "truth" / "squat", report, files["kinematics_mot"])
        assert np.isfinite(errors["rot_mean_deg"])
        assert errors["rot_mean_deg"] < MAX_ROT_MEAN_DEG, errors

        zip_path = api.download_session(session_id, out / "session.zip")
        with zipfile.ZipFile(zip_path) as zf:
            names = set(zf.namelist())
            assert set(ZIP_MEMBERS) <= names, sorted(names)
            assert any(n.startswith("OpenSimData/Model/") and n.endswith(".osim") for n in names)
            assert (
                zf.read("OpenSimData/Kinematics/squat.mot") == files["kinematics_mot"].read_bytes()
            )
            assert zf.read("MarkerData/squat.c3d") == files["markers_c3d"].read_bytes()
            assert all(not n.startswith("/") and ".." not in n.split("/") for n in names)
    return errors
