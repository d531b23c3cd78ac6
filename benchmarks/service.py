"""`markerflow bench service`: the API and the queue under load, on this machine.

One run starts a real stack on 127.0.0.1 (a uvicorn subprocess serving the production app on a
scratch, migrated SQLite database with the embedded SQLite broker, and real `celery worker`
subprocesses) and measures, side by side:

1. GET latency p50/p99 of a few read endpoints under 50 and 200 concurrent clients
   (aiohttp, connection limit = clients, a fixed number of requests per client), against
   the API as 1 uvicorn process and then as 2 (`--workers 2`), with no worker running;
2. upload throughput and the API process's peak-RSS growth while a large keypoints `.npz`
   streams in (generated on the fly, chunk by chunk: nothing that size is held in memory);
3. queue overhead per trial: wall time from `POST /trials/{id}/process` to the run's
   `finished_at`, minus the sum of its steps' seconds (2D-keypoint uploads: no pose cost);
4. batch throughput of the same trials with a worker of `--concurrency 1` and of 2.

Client and server share the machine's cores, so latencies include the client's own work.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import math
import os
import secrets
import shutil
import socket
import sys
import tempfile
import time
import uuid
import zipfile
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import aiohttp
import httpx
import numpy as np

from services.processes import LoggedProcess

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
        )


@dataclass
class Seeded:
    token: str
    static_trial: int
    dynamic_trials: list[int]
    upload_trial: int
    any_trial: int
    any_run: int


def _seed(url: str, settings: Any, config: ServiceBenchConfig, tmp: Path) -> Seeded:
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


# --- processes ---


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(check: Callable[[], bool], timeout_s: float, what: str, proc: LoggedProcess) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        proc.check_alive(what)
        if check():
            return
        time.sleep(0.2)
    raise RuntimeError(f"{what} not ready after {timeout_s} s:\n{proc.tail()}")


def _start_worker(settings: Any, env: dict[str, str], tmp: Path, concurrency: int) -> LoggedProcess:
    from services.worker.embedded import worker_command

    log = tmp / f"worker{concurrency}.log"
    cmd = worker_command(concurrency=concurrency, loglevel="INFO", pidfile=None)
    cmd[cmd.index("--hostname") + 1] = f"bench{concurrency}-{uuid.uuid4().hex[:6]}@%h"
    proc = LoggedProcess(cmd, env, log)
    _wait(lambda: READY_MARK in log.read_text(errors="replace"), 120, "the worker", proc)
    return proc


def _start_api(env: dict[str, str], tmp: Path, processes: int = 1) -> tuple[LoggedProcess, str]:
    port = _free_port()
    cmd = [sys.executable, "-m", "uvicorn", "--factory"]
    cmd += ["services.api.production:create_production_app", "--host", "127.0.0.1"]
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

    _wait(healthy, 60, "the API", proc)
    return proc, base


def _proc_status_kb(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{key}:"):
            return int(line.split()[1])
    raise RuntimeError(f"no {key} in /proc/{pid}/status")


# --- 1. latency ---


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


async def _hammer(
    client: aiohttp.ClientSession, path: str, clients: int, per_client: int, budget_s: float
) -> dict[str, Any]:
    """`clients` coroutines, each sending `per_client` GETs of `path` one after another
    (none started after `budget_s`). Latencies are of the 200 responses only."""

    async def get() -> tuple[int, str]:
        async with client.get(path) as r:
            return r.status, await r.text()

    # Warm-up: open the connections and touch the code path.
    await asyncio.gather(*(get() for _ in range(clients)), return_exceptions=True)
    latencies: list[float] = []
    errors: Counter[str] = Counter()
    first_error: list[str] = []
    deadline = time.perf_counter() + budget_s

    async def one_client() -> None:
        for _ in range(per_client):
            if time.perf_counter() > deadline:
                errors["not_sent_budget"] += 1
                continue
            t0 = time.perf_counter()
            try:
                status, text = await get()
            except (aiohttp.ClientError, TimeoutError) as exc:
                errors[type(exc).__name__] += 1
                continue
            if status != 200:
                errors[str(status)] += 1
                first_error[:] = first_error or [text[:300]]
                continue
            latencies.append(time.perf_counter() - t0)

    t0 = time.perf_counter()
    await asyncio.gather(*(one_client() for _ in range(clients)))
    elapsed = time.perf_counter() - t0
    return {  # None: no request succeeded (see error_kinds)
        "p50_ms": _pct(latencies, 50) * 1e3 if latencies else None,
        "p99_ms": _pct(latencies, 99) * 1e3 if latencies else None,
        "requests": len(latencies),
        "errors": sum(v for k, v in errors.items() if k != "not_sent_budget"),
        "error_kinds": dict(errors),
        "first_error": first_error[0] if first_error else None,
        "rps": len(latencies) / elapsed,
    }


async def _drain(client: aiohttp.ClientSession, probe: str, timeout_s: float) -> bool:
    """Wait until an authenticated GET is answered promptly again, so requests left queued in
    the API by the previous measurement do not count against the next one."""
    deadline = time.perf_counter() + timeout_s
    while time.perf_counter() < deadline:
        try:
            async with client.get(probe, timeout=aiohttp.ClientTimeout(total=5.0)) as r:
                if r.status == 200:
                    return True
        except (aiohttp.ClientError, TimeoutError):
            pass
        await asyncio.sleep(1.0)
    return False


async def _latency_level(
    base: str, token: str, paths: dict[str, str], clients: int, config: ServiceBenchConfig
) -> dict[str, dict[str, Any]]:
    # aiohttp, not httpx: on 2 shared cores httpx's client spent about twice the API's CPU,
    # so the latencies measured mostly the load generator.
    connector = aiohttp.TCPConnector(limit=clients, keepalive_timeout=120)
    async with aiohttp.ClientSession(
        base_url=base,
        headers={"Authorization": f"Bearer {token}"},
        connector=connector,
        timeout=aiohttp.ClientTimeout(total=config.request_timeout_s),
    ) as client:
        out: dict[str, dict[str, Any]] = {}
        drain_s = 2 * config.request_timeout_s
        for name, path in paths.items():
            if not await _drain(client, paths["run"], drain_s):
                # Still stalled by the last endpoint's requests: record, do not wait forever.
                out[name] = {
                    "p50_ms": None,
                    "p99_ms": None,
                    "requests": 0,
                    "errors": 0,
                    "error_kinds": {"api_stalled": 1},
                    "first_error": f"the API did not answer GET {paths['run']} in {drain_s} s",
                    "rps": 0.0,
                }
                continue
            out[name] = await _hammer(
                client, path, clients, config.requests_per_client, config.latency_budget_s
            )
        return out


def measure_latency(
    base: str, token: str, paths: dict[str, str], config: ServiceBenchConfig
) -> dict[str, dict[str, dict[str, float]]]:
    return {
        str(c): asyncio.run(_latency_level(base, token, paths, c, config)) for c in config.clients
    }


# --- 2. upload ---


class _Sink:
    """A write-only, unseekable stream whose bytes are taken out as they come."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def write(self, data: bytes) -> int:
        self._buf += data
        return len(data)

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = bytes(self._buf)
        self._buf.clear()
        return out


def npz_stream(total_bytes: int, chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
    """A keypoints `.npz` (float32 body-25 `keypoints` of about `total_bytes`, `layout`,
    `fps`), produced chunk by chunk: zipfile writes to an unseekable sink (data descriptors),
    and the same 1 MiB block of frames is repeated, so memory stays at one chunk."""
    from pipeline.pose.layouts import BODY_25

    frame_bytes = BODY_25.n_keypoints * 3 * 4
    n_frames = max(1, total_bytes // frame_bytes)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header,
        {"descr": "<f4", "fortran_order": False, "shape": (n_frames, BODY_25.n_keypoints, 3)},
    )
    rng = np.random.default_rng(SEED)
    frames_per_chunk = max(1, chunk_bytes // frame_bytes)
    block = rng.uniform(0, 1280, (frames_per_chunk, BODY_25.n_keypoints, 3)).astype("<f4")
    block_bytes = memoryview(block.tobytes())

    def npy(value: Any) -> bytes:
        buf = io.BytesIO()
        np.save(buf, value)
        return buf.getvalue()

    sink = _Sink()
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:  # type: ignore[arg-type]
        with zf.open("keypoints.npy", "w", force_zip64=True) as entry:
            entry.write(header.getvalue())
            remaining = n_frames * frame_bytes
            while remaining > 0:
                n = min(remaining, len(block_bytes))
                entry.write(block_bytes[:n])
                remaining -= n
                yield sink.take()
        zf.writestr("layout.npy", npy(np.str_(BODY_25.name)))
        zf.writestr("fps.npy", npy(np.float64(RATE_HZ)))
    yield sink.take()


def measure_upload(
    base: str, token: str, trial_id: int, api_pid: int, config: ServiceBenchConfig
) -> dict[str, float]:
    boundary = uuid.uuid4().hex
    sent = 0

    def body() -> Iterator[bytes]:
        nonlocal sent
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="kind"\r\n\r\nkeypoints\r\n'
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.npz"'
            "\r\nContent-Type: application/octet-stream\r\n\r\n"
        ).encode()
        for chunk in npz_stream(config.upload_bytes):
            sent += len(chunk)
            yield chunk
        yield f"\r\n--{boundary}--\r\n".encode()

    try:  # reset the peak RSS to the current RSS (Linux >= 4.0), so "before" is now
        Path(f"/proc/{api_pid}/clear_refs").write_text("5")
    except OSError:
        pass
    hwm_before = _proc_status_kb(api_pid, "VmHWM")
    headers = {
        "Authorization": f"Bearer {token}",
        "Content-Type": f"multipart/form-data; boundary={boundary}",
    }
    with httpx.Client(base_url=base, timeout=httpx.Timeout(config.timeout_s)) as client:
        t0 = time.perf_counter()
        r = client.put(f"{API}/trials/{trial_id}/uploads/cam0", content=body(), headers=headers)
        seconds = time.perf_counter() - t0
    if r.status_code not in (200, 201):
        raise RuntimeError(f"upload failed: {r.status_code} {r.text[:500]}")
    stored = r.json()["size_bytes"]
    if stored != sent:
        raise RuntimeError(f"upload stored {stored} bytes of {sent}")
    hwm_after = _proc_status_kb(api_pid, "VmHWM")
    return {
        "bytes": sent,
        "seconds": seconds,
        "mb_per_s": sent / MB / seconds,
        "api_peak_rss_before_mb": hwm_before * 1024 / MB,
        "api_peak_rss_after_mb": hwm_after * 1024 / MB,
        "api_peak_rss_growth_mb": (hwm_after - hwm_before) * 1024 / MB,
    }


# --- 3./4. queue ---


def _parse_time(text: str) -> float:
    dt = datetime.fromisoformat(text)
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return dt.timestamp()


def _post_process(client: httpx.Client, trial_id: int) -> tuple[int, float]:
    t0 = time.time()
    r = client.post(f"{API}/trials/{trial_id}/process", json={"pose": "stub"})
    if r.status_code != 202:
        raise RuntimeError(f"process trial {trial_id}: {r.status_code} {r.text[:500]}")
    return r.json()["id"], t0


def _wait_runs(
    client: httpx.Client, run_ids: list[int], timeout_s: float, worker: LoggedProcess
) -> dict[int, dict]:
    deadline = time.monotonic() + timeout_s
    done: dict[int, dict] = {}
    while time.monotonic() < deadline:
        for run_id in run_ids:
            if run_id in done:
                continue
            run = client.get(f"{API}/runs/{run_id}").raise_for_status().json()
            if run["status"] == "failed":
                raise RuntimeError(
                    f"run {run_id} failed: {run['error_type']}: {run['error_message']}"
                )
            if run["status"] == "done":
                done[run_id] = run
        if len(done) == len(run_ids):
            return done
        worker.check_alive("the worker")
        time.sleep(0.25)
    raise RuntimeError(f"runs {sorted(set(run_ids) - set(done))} not done after {timeout_s} s")


def measure_overhead(
    client: httpx.Client, trial_ids: list[int], worker: LoggedProcess, config: ServiceBenchConfig
) -> dict[str, Any]:
    """One trial at a time, so each measures the queue alone, not waiting behind another."""
    detail = []
    for trial_id in trial_ids:
        run_id, t0 = _post_process(client, trial_id)
        run = _wait_runs(client, [run_id], config.timeout_s, worker)[run_id]
        wall = _parse_time(run["finished_at"]) - t0
        steps = sum(s["seconds"] or 0.0 for s in run["steps"])
        detail.append(
            {
                "trial_id": trial_id,
                "run_id": run_id,
                "wall_s": wall,
                "steps_s": steps,
                "overhead_s": wall - steps,
                "steps": {s["name"]: s["seconds"] for s in run["steps"]},
            }
        )
    per_trial = [d["overhead_s"] for d in detail]
    return {
        "mean": float(np.mean(per_trial)),
        "per_trial": per_trial,
        "overhead_fraction": sum(per_trial) / sum(d["wall_s"] for d in detail),
        "detail": detail,
    }


def measure_batch(
    client: httpx.Client, trial_ids: list[int], worker: LoggedProcess, config: ServiceBenchConfig
) -> dict[str, float]:
    t0 = time.time()
    run_ids = [_post_process(client, t)[0] for t in trial_ids]
    runs = _wait_runs(client, run_ids, config.timeout_s, worker)
    end = max(_parse_time(r["finished_at"]) for r in runs.values())
    seconds = end - t0
    return {
        "trials": len(trial_ids),
        "seconds": seconds,
        "trials_per_min": len(trial_ids) * 60.0 / seconds,
    }


# --- the run ---


def run(config: ServiceBenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    from services.db.engine import dispose_engines
    from services.db.migrate import upgrade_head
    from services.settings import Settings
    from services.worker.embedded import worker_env

    say = progress or (lambda _msg: None)
    started = time.perf_counter()
    if config.workdir is not None:
        tmp = Path(config.workdir)
        tmp.mkdir(parents=True, exist_ok=True)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="markerflow-bench-service-"))
    procs: list[LoggedProcess] = []
    try:
        data_dir = tmp / "data"
        url = config.database_url or f"sqlite:///{data_dir / 'markerflow.db'}"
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
        say("migrating and seeding the database")
        upgrade_head(url)
        seeded = _seed(url, settings, config, tmp)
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

        say("starting the API and a worker (--concurrency 1)")
        api, base = _start_api(env, tmp)
        procs.append(api)
        worker = _start_worker(settings, env, tmp, 1)
        procs.append(worker)

        say(f"upload: streaming {config.upload_bytes / MB:.0f} MB")
        upload = measure_upload(base, seeded.token, seeded.upload_trial, api.pid, config)

        headers = {"Authorization": f"Bearer {seeded.token}"}
        with httpx.Client(base_url=base, headers=headers, timeout=60.0) as client:
            n_overhead = max(1, config.overhead_trials)
            overhead_trials = [seeded.static_trial, *seeded.dynamic_trials][:n_overhead]
            say(f"queue overhead: {len(overhead_trials)} trial(s), one at a time")
            overhead = measure_overhead(client, overhead_trials, worker, config)
            last_run = overhead["detail"][-1]["run_id"]

            paths = {
                "health": f"{API}/health",
                "sessions": f"{API}/sessions",
                "run": f"{API}/runs/{last_run}",
                "trial_runs": f"{API}/trials/{seeded.any_trial}/runs",
            }

            batch_trials = seeded.dynamic_trials[: config.batch_trials]
            say(f"batch: {len(batch_trials)} trials, worker --concurrency 1")
            batch1 = measure_batch(client, batch_trials, worker, config)
            worker.stop()
            procs.remove(worker)
            say("batch: worker --concurrency 2")
            worker = _start_worker(settings, env, tmp, 2)
            procs.append(worker)
            batch2 = measure_batch(client, batch_trials, worker, config)
            # Last: at high concurrency the API may stall for a while (see error_kinds).
            worker.stop()  # idle by now; its broker polling would only add noise
            procs.remove(worker)
            latency: dict[str, Any] = {}
            for n in config.api_processes:
                if n != 1:
                    api.stop()
                    procs.remove(api)
                    api, base = _start_api(env, tmp, processes=n)
                    procs.append(api)
                say(f"latency: {', '.join(map(str, config.clients))} clients, {n} API process(es)")
                latency[str(n)] = measure_latency(base, seeded.token, paths, config)

        return {
            "config": {
                **{
                    k: v
                    for k, v in asdict(config).items()
                    if k not in ("env", "database_url", "workdir")
                },
                "database": url.split(":", 1)[0],
                "broker": "embedded SQLite (kombu sqlalchemy transport)",
                "cpu_count": os.cpu_count(),
                "endpoints": paths,
            },
            "latency": latency.get("1") or next(iter(latency.values())),
            "latency_by_api_processes": latency,
            "upload": upload,
            "queue_overhead_s": overhead,
            "batch": {
                "workers_1": batch1,
                "workers_2": batch2,
                "speedup": batch2["trials_per_min"] / batch1["trials_per_min"],
            },
            "seconds": time.perf_counter() - started,
        }
    finally:
        for proc in reversed(procs):
            proc.stop()
        if config.workdir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def _fmt(x: float) -> str:
    return f"{x:.3g}" if math.isfinite(x) else str(x)


def _ms(x: float | None) -> str:
    return "failed" if x is None else f"{x:.1f}"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None else f"{a / b:.2f}x"


def _latency_tables(latency: dict[str, Any], processes: int) -> list[str]:
    lines = [f"## API latency (ms), {processes} API process{'es' if processes > 1 else ''}", ""]
    levels = list(latency)
    head = "| endpoint | " + " | ".join(f"p50 @{c} | p99 @{c}" for c in levels)
    ratio = len(levels) == 2
    if ratio:
        head += f" | p50 ratio {levels[1]}/{levels[0]} | p99 ratio"
    lines += [head + " |", "|" + "---|" * (1 + 2 * len(levels) + 2 * ratio)]
    for name in latency[levels[0]]:
        cells = []
        for c in levels:
            v = latency[c][name]
            cells += [_ms(v["p50_ms"]), _ms(v["p99_ms"])]
        if ratio:
            a, b = latency[levels[0]][name], latency[levels[1]][name]
            cells += [_ratio(b["p50_ms"], a["p50_ms"]), _ratio(b["p99_ms"], a["p99_ms"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "| endpoint | " + " | ".join(f"ok req/s @{c} | errors @{c}" for c in levels)]
    lines[-1] += " |"
    lines.append("|" + "---|" * (1 + 2 * len(levels)))
    for name in latency[levels[0]]:
        cells = []
        for c in levels:
            v = latency[c][name]
            kinds = ", ".join(f"{k}: {n}" for k, n in v["error_kinds"].items()) or "0"
            cells += [f"{v['rps']:.0f}", f"{v['errors']} ({kinds})" if v["errors"] else kinds]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def summary(result: dict[str, Any]) -> str:
    lines: list[str] = []
    for n, latency in result["latency_by_api_processes"].items():
        lines += _latency_tables(latency, int(n))
    u = result["upload"]
    lines += [
        "## Upload",
        "",
        f"{u['bytes'] / MB:.0f} MB in {u['seconds']:.2f} s = **{u['mb_per_s']:.0f} MB/s**; "
        f"API peak RSS {u['api_peak_rss_before_mb']:.0f} -> {u['api_peak_rss_after_mb']:.0f} MB "
        f"(growth **{u['api_peak_rss_growth_mb']:.1f} MB**, "
        f"{u['api_peak_rss_growth_mb'] / (u['bytes'] / MB) * 100:.2f}% of the file)",
        "",
        "## Queue overhead per trial (wall from POST /process to done, minus step seconds)",
        "",
        "| trial | wall s | steps s | overhead s |",
        "|---|---|---|---|",
    ]
    q = result["queue_overhead_s"]
    for d in q["detail"]:
        lines.append(
            f"| {d['trial_id']} | {d['wall_s']:.2f} | {d['steps_s']:.2f} | {d['overhead_s']:.2f} |"
        )
    lines += [
        "",
        f"mean **{q['mean']:.2f} s** ({q['overhead_fraction'] * 100:.0f}% of wall time)",
        "",
    ]
    b = result["batch"]
    w1, w2 = b["workers_1"], b["workers_2"]
    lines += [
        f"## Batch throughput ({w1['trials']} trials, {result['config']['cpu_count']} CPUs)",
        "",
        "| worker | seconds | trials/min |",
        "|---|---|---|",
        f"| --concurrency 1 | {w1['seconds']:.1f} | {w1['trials_per_min']:.2f} |",
        f"| --concurrency 2 | {w2['seconds']:.1f} | {w2['trials_per_min']:.2f} |",
        "",
        f"speedup 2 vs 1: **{_fmt(b['speedup'])}x**",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller counts, 200 MB upload")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument("--database-url", default=None, help="default: a scratch SQLite file")
    args = parser.parse_args(argv)
    config = ServiceBenchConfig.quick_config() if args.quick else ServiceBenchConfig()
    if args.database_url:
        config = ServiceBenchConfig(**{**asdict(config), "database_url": args.database_url})
    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        print(f"... [{time.perf_counter() - t0:5.0f} s] {msg}", file=sys.stderr, flush=True)

    result = run(config, progress=progress)
    print(summary(result))
    if args.json:
        from benchmarks.accuracy import write_json

        write_json(result, args.json)
    return result


if __name__ == "__main__":
    main()
