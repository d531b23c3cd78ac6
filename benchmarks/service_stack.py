"""`bench service`'s stack: its config and constants, the seeded database, and the API and
worker subprocesses on 127.0.0.1."""

from __future__ import annotations

import os
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from services.processes import LoggedProcess, free_port

MB = 1_000_000
GIB = 1024**3
API = "/api/v1"
ENDPOINTS = ("health", "sessions", "run", "trial_runs")
SEED = 3
RATE_HZ = 60.0
READY_MARK = " ready."

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ServiceBenchConfig:
    quick: bool = False
    clients: tuple[int, ...] = (50, 200)
    #: The latency is measured against the API run as this many uvicorn processes, in turn.
    api_processes: tuple[int, ...] = (1, 2)
    #: Requests each client sends to each endpoint (bounded, so the run is bounded).
    requests_per_client: int = 10
    #: Closed-loop throughput of the DB-backed endpoints: this many clients for this long.
    throughput_clients: int = 50
    throughput_s: float = 10.0
    #: Open loop: this many dashboards, each polling one DB-backed endpoint at this rate.
    open_loop_clients: int = 200
    open_loop_hz: float = 1.0
    open_loop_s: float = 30.0
    #: Per endpoint and level: clients send no new request after this many seconds, and one
    #: request gives up after `request_timeout_s` (counted as an error), so a run is bounded.
    latency_budget_s: float = 60.0
    request_timeout_s: float = 60.0
    upload_bytes: int = GIB
    #: Trials timed one at a time for the queue overhead: the session's static, then dynamics.
    overhead_trials: int = 3
    batch_trials: int = 6
    motion: str = "squat"
    duration_s: float = 2.0
    #: Extra sessions (each with 2 trials and a queued run) so the list endpoints have rows.
    seed_sessions: int = 4
    #: None: a scratch SQLite file; else a migrated-on-the-spot database URL (e.g. PostgreSQL).
    database_url: str | None = None
    #: A PostgreSQL server's URL (any database on it): the run creates a scratch database
    #: there and drops it afterwards. Wins over `database_url`.
    postgres_server: str | None = None
    #: CPUs (taskset list, e.g. "1") for the API processes and for this process, the load
    #: generator; None: unpinned. Pinned apart, the client's work stops showing as API latency.
    api_cpus: str | None = None
    client_cpus: str | None = None
    timeout_s: float = 600.0
    env: dict[str, str] = field(default_factory=dict)
    #: Keep the database, logs and uploads here (default: a temporary folder, removed).
    workdir: Path | None = None

    @classmethod
    def quick_config(cls) -> ServiceBenchConfig:
        return cls(
            quick=True,
            requests_per_client=3,
            latency_budget_s=10.0,
            request_timeout_s=15.0,
            upload_bytes=200 * MB,
            overhead_trials=2,
            batch_trials=3,
            throughput_s=5.0,
            open_loop_s=10.0,
        )


@dataclass
class Seeded:
    token: str
    static_trial: int
    dynamic_trials: list[int]
    upload_trial: int
    any_trial: int
    any_run: int


def seed_stack(url: str, settings: Any, config: ServiceBenchConfig, tmp: Path) -> Seeded:
    """A user with a token; a session (static + dynamic trials, keypoint uploads, no runs) to
    process; `seed_sessions` more sessions with trials and queued runs; a trial to upload to."""
    from pipeline.camera import cameras_to_dict
    from pipeline.config import CameraSelection, RunConfig
    from pipeline.stage_configs import DEFAULT_ENHANCER
    from pipeline.synthetic.trials import synthesize_trial
    from pipeline.synthetic.views import fixed_pair, write_keypoint_upload
    from services.db import accounts, capture, runs, subjects
    from services.db.engine import session_scope
    from services.db.enums import TrialKind, TrialStatus, UploadKind
    from services.storage import LocalArtifactStore, upload_key

    store = LocalArtifactStore.from_settings(settings)
    cams = fixed_pair()
    calibration = cameras_to_dict(cams)
    static = synthesize_trial("static", SEED, rate_hz=RATE_HZ)
    dynamic = synthesize_trial(config.motion, SEED, rate_hz=RATE_HZ, duration_s=config.duration_s)
    n_dynamic = max(config.batch_trials, config.overhead_trials - 1, 1)
    files = {
        kind: [
            write_keypoint_upload(
                trial.keypoints_clean, cam, tmp / f"{kind}_{cam.name}.npz", "synthetic"
            )
            for cam in cams
        ]
        for kind, trial in (("static", static), ("dynamic", dynamic))
    }
    with session_scope(url) as db:
        user, issued = accounts.create_user_with_token(
            db, email=f"bench-{uuid.uuid4().hex[:8]}@x.org"
        )
        subject = subjects.create_subject(
            db,
            owner_id=user.id,
            name="synthetic",
            height_m=static.subject.height_m,
            mass_kg=static.subject.mass_kg,
        )

        def session() -> Any:
            return capture.create_session(
                db, owner_id=user.id, subject_id=subject.id, calibration=calibration
            )

        def trial_with_uploads(sess: Any, name: str, kind: TrialKind) -> Any:
            row = capture.create_trial(db, sess, name=name, kind=kind)
            for cam, src in zip(cams, files[kind.value], strict=True):
                key = upload_key(sess.id, row.id, uuid.uuid4(), UploadKind.KEYPOINTS)
                stored = store.put_file(key, src)
                capture.add_upload(
                    db,
                    row,
                    camera=cam.name,
                    kind=UploadKind.KEYPOINTS,
                    filename=src.name,
                    storage_key=key,
                    size_bytes=stored.size,
                    sha256=stored.sha256,
                )
            capture.set_trial_status(db, row, TrialStatus.UPLOADED)
            return row

        main = session()
        static_row = trial_with_uploads(main, "static", TrialKind.STATIC)
        dyn = [trial_with_uploads(main, f"dyn{i}", TrialKind.DYNAMIC) for i in range(n_dynamic)]
        any_trial = any_run = 0
        settings_ = RunConfig(selection=CameraSelection(tuple(c.name for c in cams))).to_dict()
        for s in range(config.seed_sessions):
            sess = session()
            for i, kind in enumerate((TrialKind.STATIC, TrialKind.DYNAMIC)):
                row = trial_with_uploads(sess, f"seed{s}_{i}", kind)
                run = runs.create_run(
                    db,
                    row,
                    pipeline_version="bench",
                    model_versions={"enhancer": {"name": DEFAULT_ENHANCER}},
                    settings=settings_,
                )
                capture.set_trial_status(db, row, TrialStatus.QUEUED)
                db.flush()
                any_trial, any_run = row.id, run.id
        upload_sess = session()
        upload_row = capture.create_trial(db, upload_sess, name="upload", kind=TrialKind.DYNAMIC)
        db.flush()
        return Seeded(
            token=issued.plaintext,
            static_trial=static_row.id,
            dynamic_trials=[t.id for t in dyn],
            upload_trial=upload_row.id,
            any_trial=any_trial,
            any_run=any_run,
        )


@dataclass
class Stack:
    """What the API and worker subprocesses need: settings, environment, the seeded rows."""

    url: str
    settings: Any
    env: dict[str, str]
    seeded: Seeded


def prepare_stack(
    config: ServiceBenchConfig, tmp: Path, url: str | None, progress: Progress
) -> Stack:
    """Settings on `url` (default: a SQLite file in `tmp`), migrated and seeded, and the
    subprocesses' environment (this one's, less any MARKERFLOW_* of the caller's)."""
    import secrets

    from services.db.engine import dispose_engines
    from services.db.migrate import upgrade_head
    from services.settings import Settings
    from services.worker.embedded import worker_env

    data_dir = tmp / "data"
    url = url or f"sqlite:///{data_dir / 'markerflow.db'}"
    secret = secrets.token_urlsafe(32)
    max_upload = max(2 * GIB, config.upload_bytes + 64 * MB)
    settings = Settings(
        data_dir=data_dir,
        database_url=url,
        redis_url=None,
        secret_key=secret,
        max_upload_bytes=max_upload,
    )
    settings.ensure_dirs()
    progress("migrating and seeding the database")
    upgrade_head(url)
    seeded = seed_stack(url, settings, config, tmp)
    dispose_engines(url)
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("MARKERFLOW_")}
    extra = {
        "MARKERFLOW_SECRET_KEY": secret,
        "MARKERFLOW_MAX_UPLOAD_BYTES": str(max_upload),
        "MARKERFLOW_DEFAULT_POSE": "stub",
        "MARKERFLOW_WORKER_STATIC_WAIT_S": "1",
        **config.env,
    }
    saved = dict(os.environ)
    try:  # worker_env starts from os.environ; give it ours without MARKERFLOW_* leftovers
        os.environ.clear()
        os.environ.update(base_env)
        env = worker_env(settings, extra)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return Stack(url=url, settings=settings, env=env, seeded=seeded)


@contextmanager
def scratch_postgres(server_url: str) -> Iterator[str]:
    """A new, empty database on the PostgreSQL server at `server_url`, dropped on exit."""
    from sqlalchemy import text

    from services.db.engine import make_engine, normalize_url

    server = normalize_url(server_url)
    if server.get_backend_name() != "postgresql":
        raise ValueError(f"--postgres needs a postgresql:// URL, not {server_url!r}")
    name = f"markerflow_bench_{uuid.uuid4().hex[:10]}"
    admin = make_engine(server, isolation_level="AUTOCOMMIT", pool_size=1, max_overflow=0)
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        try:
            yield server.set(database=name).render_as_string(hide_password=False)
        finally:
            from services.db.engine import dispose_engines

            dispose_engines(server.set(database=name).render_as_string(hide_password=False))
            with admin.connect() as conn:  # FORCE: a killed API may leave sessions behind
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


@contextmanager
def pinned(cpus: str | None) -> Iterator[None]:
    """This process (the load generator) on `cpus` (e.g. "0" or "0,1") for the block."""
    if not cpus:
        yield
        return
    before = os.sched_getaffinity(0)
    wanted = {int(c) for part in cpus.split(",") for c in _cpu_range(part)}
    os.sched_setaffinity(0, wanted)
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def _cpu_range(part: str) -> range:
    lo, _, hi = part.partition("-")
    return range(int(lo), int(hi or lo) + 1)


# --- processes ---


def wait_ready(check: Callable[[], bool], timeout_s: float, what: str, proc: LoggedProcess) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        proc.check_alive(what)
        if check():
            return
        time.sleep(0.2)
    raise RuntimeError(f"{what} not ready after {timeout_s} s:\n{proc.tail()}")


def start_worker(settings: Any, env: dict[str, str], tmp: Path, concurrency: int) -> LoggedProcess:
    from services.worker.embedded import worker_command

    log = tmp / f"worker{concurrency}.log"
    cmd = worker_command(concurrency=concurrency, loglevel="INFO", pidfile=None)
    cmd[cmd.index("--hostname") + 1] = f"bench{concurrency}-{uuid.uuid4().hex[:6]}@%h"
    proc = LoggedProcess(cmd, env, log)
    wait_ready(lambda: READY_MARK in log.read_text(errors="replace"), 120, "the worker", proc)
    return proc


def start_api(
    env: dict[str, str], tmp: Path, processes: int = 1, cpus: str | None = None
) -> tuple[LoggedProcess, str]:
    port = free_port()
    cmd = ["taskset", "-c", cpus] if cpus else []
    cmd += [sys.executable, "-m", "uvicorn", "--factory"]
    cmd += ["services.composition:create_production_app", "--host", "127.0.0.1"]
    cmd += ["--port", str(port), "--log-level", "warning", "--no-access-log"]
    if processes > 1:
        cmd += ["--workers", str(processes)]
    # Longer than any gap in the load, so no idle keep-alive connection is closed under a
    # client that is about to reuse it (uvicorn's default is 5 s).
    cmd += ["--timeout-keep-alive", "120"]
    proc = LoggedProcess(cmd, env, tmp / f"api{processes}.log")
    base = f"http://127.0.0.1:{port}"

    def healthy() -> bool:
        try:
            return httpx.get(f"{base}{API}/health", timeout=2.0).status_code == 200
        except httpx.HTTPError:
            return False

    wait_ready(healthy, 60, "the API", proc)
    return proc, base


def tree_cpu_s(pid: int) -> float:
    """CPU seconds (user + system) that process ``pid`` and its live descendants have used:
    uvicorn's ``--workers`` are its children."""
    stats: dict[int, tuple[int, float]] = {}  # pid -> (parent, cpu seconds)
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:  # gone meanwhile
            continue
        fields = text[text.rindex(")") + 2 :].split()  # after "pid (comm) "
        ticks = int(fields[11]) + int(fields[12])  # utime, stime
        stats[int(stat.parent.name)] = (int(fields[1]), ticks / os.sysconf("SC_CLK_TCK"))
    tree, total, grew = {pid}, 0.0, True
    while grew:
        grew = False
        for p, (parent, _) in stats.items():
            if parent in tree and p not in tree:
                tree.add(p)
                grew = True
    for p in tree:
        total += stats.get(p, (0, 0.0))[1]
    return total


def proc_status_kb(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{key}:"):
            return int(line.split()[1])
    raise RuntimeError(f"no {key} in /proc/{pid}/status")
