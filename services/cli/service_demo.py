"""`markerflow demo --service`: the whole service on this machine, fed a synthetic session.

Starts `markerflow serve` (SQLite, embedded broker, stub pose detector) in ./.markerflow-demo,
creates a user and token, uploads a rendered static + walk + squat session through the REST
API, processes it, compares the joint angles with the ground truth, and prints where the
results, the API docs and the dashboard are. The server stops at the end unless `keep`.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import IO, Any

import typer

from services.cli.errors import stderr

DEMO_DIR = Path(".markerflow-demo")
DEMO_EMAIL = "demo@markerflow.local"
HEALTH_TIMEOUT_S = 90.0
RUN_TIMEOUT_S = 900.0
MOTIONS = ("static", "walk", "squat")


class DemoError(RuntimeError):
    """The demo cannot go on; the message says why."""


def _serve_command(port: int) -> list[str]:
    script = Path(sys.executable).with_name("markerflow")
    fallback = [sys.executable, "-c", "from services.cli.main import app; app()"]
    base = [str(script)] if script.is_file() else fallback
    return [*base, "serve", "--host", "127.0.0.1", "--port", str(port)]


def _demo_env(data_dir: Path) -> dict[str, str]:
    env = dict(os.environ)
    for var in ("MARKERFLOW_DATABASE_URL", "MARKERFLOW_REDIS_URL", "MARKERFLOW_ARTIFACTS_DIR"):
        env.pop(var, None)
    env["MARKERFLOW_DATA_DIR"] = str(data_dir)
    env["MARKERFLOW_DEFAULT_POSE"] = "stub"
    # No MARKERFLOW_SECRET_KEY: serve keeps a random one in the demo's data dir.
    return env


def _wait_healthy(base_url: str, proc: subprocess.Popen[bytes], log: Path) -> None:
    import httpx

    deadline = time.monotonic() + HEALTH_TIMEOUT_S
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise DemoError(f"markerflow serve exited with code {proc.returncode}; see {log}")
        try:
            if httpx.get(f"{base_url}/api/v1/health", timeout=2.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise DemoError(f"the API did not answer within {HEALTH_TIMEOUT_S:g} s; see {log}")


def _demo_token(database_url: str) -> str:
    """A fresh token for the demo user (created on the first run)."""
    from services.db import accounts
    from services.db.engine import session_scope

    with session_scope(database_url) as db:
        user = accounts.get_user_by_email(db, DEMO_EMAIL)
        if user is None:
            user = accounts.create_user(db, email=DEMO_EMAIL)
        return accounts.create_token(db, user, name=f"demo-{uuid.uuid4().hex[:6]}").plaintext


def _errors(truth_dir: Path, report_path: Path, mot_path: Path) -> dict[str, float]:
    from pipeline.io.mot import read_mot
    from pipeline.metrics import kinematic_error
    from pipeline.synthetic.sessions import truth_kinematics

    report = json.loads(report_path.read_text())
    first = report["steps"]["triangulation"]["first_frame"]["cam0"]
    return kinematic_error(truth_kinematics(truth_dir, first), read_mot(mot_path)).summary()


def _run_flow(base_url: str, token: str, data_dir: Path) -> Path:
    from pipeline.synthetic.sessions import SessionConfig, write_session
    from services.client import Client

    root = data_dir / "sessions" / time.strftime("%Y%m%d-%H%M%S")
    stderr.print(f"writing a synthetic session ({', '.join(MOTIONS)}) to {root} ...")
    write_session(
        root, SessionConfig(motions=MOTIONS, seed=7, duration_s=3.0, resolution=(1280, 720))
    )
    doc = json.loads((root / "session.json").read_text())
    calibration = doc["calibration"]
    if isinstance(calibration, str):
        calibration = json.loads((root / calibration).read_text())
    out = root / "results"
    with Client(base_url, token) as api:
        subj = doc["subject"]
        subject = api.create_subject("demo", subj["height_m"], subj["mass_kg"], sex=subj["sex"])
        session = api.create_session(subject["id"], calibration)
        trials: dict[int, dict[str, Any]] = {}
        for t in doc["trials"]:
            trial = api.create_trial(session["id"], t["name"], t["kind"])
            for cam, rel in t["videos"].items():
                api.upload(trial["id"], cam, root / rel)
            trials[trial["id"]] = t
        stderr.print(f"uploaded session {session['id']}; processing {len(trials)} trials ...")
        queued = api.process_session(session["id"])
        for run in queued:
            done = api.wait_run(run["id"], timeout_s=RUN_TIMEOUT_S)
            t = trials[done["trial_id"]]
            if done["status"] != "done":
                raise DemoError(
                    f"trial {t['name']}: run {done['id']} failed: {done['error_message']}"
                )
            files = api.download_run(done["id"], out / t["name"])
            if t["kind"] == "dynamic" and "kinematics_mot" in files:
                e = _errors(
                    root / "truth" / t["name"], files["report_json"], files["kinematics_mot"]
                )
                typer.echo(
                    f"  {t['name']:<8} joint angles vs truth: mean {e['rot_mean_deg']:.1f} deg, "
                    f"max {e['rot_max_deg']:.1f} deg; translations {e['trans_mean_mm']:.0f} mm"
                )
            else:
                typer.echo(f"  {t['name']:<8} done (scaling trial)")
        zip_path = api.download_session(session["id"], out / f"session_{session['id']}.zip")
    return zip_path


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=40)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def service_demo(keep: bool = False, port: int = 8000) -> None:
    """Run the demo; with `keep`, leave the server up until Ctrl-C."""
    from services.client import ApiResponseError, RunTimeout
    from services.settings import Settings

    data_dir = DEMO_DIR.resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    env = _demo_env(data_dir)
    base_url = f"http://127.0.0.1:{port}"
    log_path = data_dir / "serve.log"
    log: IO[bytes] = open(log_path, "ab")  # noqa: SIM115 (closed below)
    stderr.print(f"starting markerflow serve on {base_url} (data in {data_dir}, log {log_path})")
    proc = subprocess.Popen(_serve_command(port), env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        _wait_healthy(base_url, proc, log_path)
        settings = Settings(data_dir=data_dir, environment="test")
        token = _demo_token(settings.database_url)
        zip_path = _run_flow(base_url, token, data_dir)
        typer.echo(f"artifacts:  {settings.artifacts_dir}")
        typer.echo(f"zip:        {zip_path}")
        typer.echo(f"API docs:   {base_url}/docs")
        typer.echo(f"dashboard:  {base_url}/  (sign in with the token below)")
        typer.echo(f"token:      {token}")
        if keep:
            stderr.print("the server keeps running; press Ctrl-C to stop it")
            try:
                while proc.poll() is None:
                    time.sleep(0.5)
            except KeyboardInterrupt:
                pass
    except (DemoError, ApiResponseError, RunTimeout) as exc:
        stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=1) from None
    finally:
        _stop(proc)
        log.close()
