"""`markerflow demo --service`: the whole service on this machine, fed a real recording and
a synthetic session.

Starts `markerflow serve` (SQLite, embedded broker) in ./.markerflow-demo and creates a user
and token. First the real Pose2Sim sample (installed by `markerflow models fetch`) goes
through the REST API and the queued worker with the real pose model, and its result is
printed (services.cli.demo_sample); then a rendered static + walk + squat session (stub pose,
the server's default here) is processed and compared with its ground truth. Last, where the
results, the API docs and the dashboard are. The server stops at the end unless `keep`.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import typer

from pipeline.report import ReportError, read_report
from services.cli.errors import stderr
from services.cli.session_upload import process_uploaded, upload_session_folder
from services.client import ApiResponseError, Client, RunTimeout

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

    tri = read_report(report_path).steps.triangulation
    if tri is None:
        raise DemoError(f"{report_path}: the run has kinematics but no triangulation")
    first = tri.first_frame["cam0"]  # cam0's frame i shows the truth's frame i
    return kinematic_error(truth_kinematics(truth_dir, first), read_mot(mot_path)).summary()


def _render_synthetic(data_dir: Path) -> Path:
    """The synthetic session's folder, rendered (it runs while the real sample is processed)."""
    from pipeline.synthetic.sessions import SessionConfig, write_session

    root = data_dir / "sessions" / time.strftime("%Y%m%d-%H%M%S")
    write_session(
        root, SessionConfig(motions=MOTIONS, seed=7, duration_s=3.0, resolution=(1280, 720))
    )
    return root


def _run_synthetic(api: Client, root: Path) -> tuple[int, Path]:
    """Upload and process the rendered synthetic session; print each trial's errors against
    its truth; (session id, the session's zip)."""
    out = root / "results"
    uploaded = upload_session_folder(api, root, "demo")
    stderr.print(
        f"uploaded session {uploaded.session_id}; processing {len(uploaded.trials)} trials ..."
    )
    typer.echo("Synthetic two-camera session (stub pose), joint angles against the truth:")
    for queued in process_uploaded(api, uploaded, uploaded.overrides()):
        done = api.wait_run(queued["id"], timeout_s=RUN_TIMEOUT_S)
        t = uploaded.trials[done["trial_id"]]
        if done["status"] != "done":
            raise DemoError(f"trial {t.name}: run {done['id']} failed: {done['error_message']}")
        files = api.download_run(done["id"], out / t.name)
        if t.kind == "dynamic" and "kinematics_mot" in files:
            e = _errors(root / "truth" / t.name, files["report_json"], files["kinematics_mot"])
            typer.echo(
                f"  {t.name:<8} mean {e['rot_mean_deg']:.1f} deg, max {e['rot_max_deg']:.1f} deg; "
                f"translations {e['trans_mean_mm']:.0f} mm"
            )
        else:
            typer.echo(f"  {t.name:<8} done (scaling trial)")
    zip_path = api.download_session(uploaded.session_id, out / f"session_{uploaded.session_id}.zip")
    return uploaded.session_id, zip_path


def _stop(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=40)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _check_port(port: int) -> None:
    """DemoError naming --port when something already listens there (its health check would
    answer for ours)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            raise DemoError(
                f"port {port} is in use; stop what listens there or pick another with "
                f"`markerflow demo --service --port N` (`make demo PORT=N`)"
            ) from None


@dataclass(frozen=True)
class DemoServer:
    base_url: str
    token: str
    data_dir: Path
    proc: subprocess.Popen[bytes]

    def wait(self) -> None:
        """Until the server exits or Ctrl-C."""
        stderr.print("the server keeps running; press Ctrl-C to stop it")
        try:
            while self.proc.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass


@contextmanager
def demo_server(data_dir: Path, port: int = 8000) -> Iterator[DemoServer]:
    """`markerflow serve` on `port` with its data in `data_dir`, and a token for the demo
    user; stopped on leaving."""
    from services.settings import Settings

    _check_port(port)
    data_dir.mkdir(parents=True, exist_ok=True)
    base_url = f"http://127.0.0.1:{port}"
    log_path = data_dir / "serve.log"
    stderr.print(f"starting markerflow serve on {base_url} (data in {data_dir}, log {log_path})")
    with open(log_path, "ab") as log:
        env = _demo_env(data_dir)
        proc = subprocess.Popen(_serve_command(port), env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            _wait_healthy(base_url, proc, log_path)
            token = _demo_token(Settings(data_dir=data_dir, environment="test").database_url)
            yield DemoServer(base_url, token, data_dir, proc)
        finally:
            _stop(proc)


def _print_where(server: DemoServer, sessions: dict[str, int], zip_path: Path) -> None:
    from services.settings import Settings

    base_url = server.base_url
    settings = Settings(data_dir=server.data_dir, environment="test")
    typer.echo(f"artifacts:  {settings.artifacts_dir}")
    typer.echo(f"zip:        {zip_path}")
    typer.echo(f"API docs:   {base_url}/docs")
    typer.echo(f"dashboard:  {base_url}/sessions  (sign in with the token below)")
    for label, session_id in sessions.items():
        typer.echo(f"  {label + ':':<11}{base_url}/sessions/{session_id}")
    typer.echo(f"token:      {server.token}")


def service_demo(keep: bool = False, port: int = 8000) -> None:
    """Run the demo; with `keep`, leave the server up until Ctrl-C."""
    from services.cli.demo_sample import SampleRunError, run_sample

    data_dir = DEMO_DIR.resolve()
    try:
        _check_port(port)  # before rendering anything
        # The synthetic session renders while the server boots (one core, mostly imports).
        with ThreadPoolExecutor(max_workers=1) as pool:
            rendered = pool.submit(_render_synthetic, data_dir)
            stderr.print(f"rendering a synthetic session ({', '.join(MOTIONS)}) meanwhile ...")
            with (
                demo_server(data_dir, port) as server,
                Client(server.base_url, server.token) as api,
            ):
                real = run_sample(api, data_dir)
                synthetic_id, zip_path = _run_synthetic(api, rendered.result())
                sessions = {"real": real.session_id, "synthetic": synthetic_id}
                _print_where(server, sessions, zip_path)
                if keep:
                    server.wait()
    except (DemoError, SampleRunError, ApiResponseError, RunTimeout, ReportError) as exc:
        stderr.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=1) from None
