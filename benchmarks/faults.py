"""`markerflow bench faults`: break a running `markerflow serve` on purpose and measure how
it recovers, with no human step.

Faults, each on a real run (a rendered two-camera static trial, stub pose detector):
- `worker_kill9`: kill -9 of the worker's main process while the pose step runs.
- `redis_worker_kill9`: the same with Redis as the broker (a private redis-server), a second
  run queued behind the first; the supervisor must redeliver the dead worker's task at once,
  not after the visibility timeout (the bound: `RECOVERY_BOUND_S`).
- `pool_child_kill9`: kill -9 of the pool process running the task.
- `api_kill_mid_upload`: kill -9 of serve while a video streams in; restart, retry the upload.
- `broker_restart`: the Redis broker (a private, append-only redis-server) stopped for 2 s
  while the pose step runs, then started again.
- `disk_full`: the artifact store on a tiny tmpfs (needs root), nearly full, gets an upload.

`no_fault` is the same run left alone, for comparison. For each: the seconds from the fault
to recovery (the run done, or the retried upload
stored), and the runs lost (not done in time) and duplicated (more than one run, or an
artifact stored twice). Then the hostile-input corpus (benchmarks.hostile_inputs) over HTTP:
how many cases, how many answered 5xx, and any that got another code than expected; and
`big_bodies` (benchmarks.big_bodies): the server's memory while 192 MB bodies are refused.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

from benchmarks.big_bodies import big_bodies
from benchmarks.fault_runs import (
    CAMERAS,
    finish,
    new_trial,
    scene,
    start_run_and_wait_for_pose,
    video,
)
from benchmarks.fault_stack import PrivateRedis, ServeStack, wait_for
from benchmarks.hostile_inputs import Ids, cases, request_args

#: From a worker's kill -9 to its run done (issue 27).
RECOVERY_BOUND_S = 60.0


def worker_kill(
    stack: ServeStack, session: Path, *, child: bool, behind: int = 0
) -> dict[str, Any]:
    """`behind`: runs queued behind the killed one; each must finish too, once."""
    with stack.client() as api:
        others = [new_trial(api, session)[2] for _ in range(behind)]  # ready before the run
        trial_id, run_id = start_run_and_wait_for_pose(api, session)
        queued = [(other, api.process_trial(other)["id"]) for other in others]
        if child:
            victims = stack.pool_children()
            if not victims:
                return {"skipped": "no pool process found"}
            pid = victims[0]
        else:
            pid = stack.worker_pid() or 0
        os.kill(pid, signal.SIGKILL)
        t0 = time.monotonic()
        back, at_kill = None, None
        if not child:  # the supervisor's restart, as /health sees it
            at_kill = _degraded_within(stack, 5.0)
            back = round(wait_for(lambda: _restarted(stack), 120, "the worker's restart"), 1)
        result = finish(api, stack, run_id, trial_id, t0)
        for other_trial, other_run in queued:
            other = finish(api, stack, other_run, other_trial, t0)
            result["runs_lost"] += other["runs_lost"]
            result["runs_duplicated"] += other["runs_duplicated"]
        result["runs"] = 1 + len(queued)
        result["health_degraded_after_s"] = at_kill
        result["worker_back_s"] = back
        result["health_after"] = stack.health()["worker"]
        return {"killed_pid": pid, **result}


def _redelivered(stack: ServeStack) -> list[int]:
    """The supervisor's count of redelivered tasks, per restart, from serve's log."""
    log = (stack.tmp / "serve.log").read_text(errors="replace")
    return [int(n) for n in re.findall(r"(\d+) task\(s\) redelivered", log)]


def redis_worker_kill(tmp: Path, session: Path, redis_url: str | None = None) -> dict[str, Any]:
    """worker_kill on a serve whose broker is Redis (`redis_url`, or a private redis-server),
    with the default visibility timeout: only the supervisor's redelivery can beat the bound."""
    broker = None
    if redis_url is None:
        broker = PrivateRedis(tmp / "redis")
        broker.start()
        redis_url = broker.url
    stack = ServeStack(tmp / "stack", redis_url=redis_url)
    try:
        stack.start()
        result = worker_kill(stack, session, child=False, behind=1)
        recovery = result.get("recovery_s")
        return {
            **result,
            "broker": "private redis-server" if broker else redis_url,
            "redelivered_at_restart": _redelivered(stack),
            "recovery_bound_s": RECOVERY_BOUND_S,
            "within_bound": recovery is not None and recovery <= RECOVERY_BOUND_S,
        }
    finally:
        stack.stop()
        if broker is not None:
            broker.stop()


def _degraded_within(stack: ServeStack, timeout_s: float) -> float | None:
    """Seconds until /health said `degraded` (the kill takes a moment to land), or None."""
    try:
        return round(
            wait_for(lambda: stack.health()["status"] == "degraded", timeout_s, "degraded"), 2
        )
    except TimeoutError:
        return None


def _restarted(stack: ServeStack) -> bool:
    worker = stack.health()["worker"]
    return bool(worker["alive"]) and "0 restart" not in worker["detail"]


def baseline(stack: ServeStack, session: Path) -> dict[str, Any]:
    """The same run with no fault: what the recovery times compare with."""
    with stack.client() as api:
        _, _, trial_id = new_trial(api, session)
        t0 = time.monotonic()
        run_id = api.process_trial(trial_id)["id"]
        return finish(api, stack, run_id, trial_id, t0)


def _held_multipart(
    path: Path, halfway: threading.Event, resume: threading.Event, chunk: int = 16 * 1024
) -> Iterator[bytes]:
    """The multipart body of `path`, which stops after half its bytes (setting `halfway`)
    until `resume` is set, so the kill lands mid-upload however fast the machine is."""
    boundary = "faultsboundary"
    yield (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="v.mp4"\r\n'
        "Content-Type: application/octet-stream\r\n\r\n"
    ).encode()
    data = path.read_bytes()
    half = len(data) // 2
    yield data[:half]
    halfway.set()
    resume.wait(timeout=60)
    for i in range(half, len(data), chunk):
        yield data[i : i + chunk]
    yield f"\r\n--{boundary}--\r\n".encode()


def api_kill_mid_upload(stack: ServeStack, session: Path) -> dict[str, Any]:
    with stack.client() as api:
        _, _, trial_id = new_trial(api, session, upload=False)
    url = f"{stack.base_url}/api/v1/trials/{trial_id}/uploads/cam0"
    headers = {
        "Authorization": f"Bearer {stack.token()}",
        "Content-Type": "multipart/form-data; boundary=faultsboundary",
    }
    outcome: dict[str, Any] = {}
    halfway, killed = threading.Event(), threading.Event()

    def send() -> None:
        try:
            body = _held_multipart(video(session, "cam0"), halfway, killed)
            outcome["status"] = httpx.put(
                url, content=body, headers=headers, timeout=60
            ).status_code
        except httpx.HTTPError as exc:
            outcome["error"] = type(exc).__name__

    sender = threading.Thread(target=send)
    sender.start()
    if not halfway.wait(timeout=30):
        raise RuntimeError("the upload never reached its halfway point")
    time.sleep(0.3)  # let serve write the first half to its .part file
    stack.kill_serve()
    killed.set()
    t0 = time.monotonic()
    sender.join(timeout=30)
    stack.start()
    partials = [str(p) for p in stack.settings.artifacts_dir.rglob(".*.part")]
    with stack.client() as api:
        rows = api.request("GET", f"/trials/{trial_id}/uploads").json()["count"]
        retried = api.upload(trial_id, "cam0", video(session, "cam0"))
        recovery = time.monotonic() - t0
        after = api.request("GET", f"/trials/{trial_id}/uploads").json()["count"]
    return {
        "recovery_s": round(recovery, 1),
        "runs_lost": 0,
        "runs_duplicated": 0,
        "upload_while_killed": outcome,
        "upload_rows_after_kill": rows,
        "partial_files_after_restart": partials,
        "retry_kind": retried["kind"],
        "upload_rows_after_retry": after,
    }


def broker_restart(tmp: Path, session: Path) -> dict[str, Any]:
    broker = PrivateRedis(tmp / "redis")
    broker.start()
    stack = ServeStack(tmp / "redis-stack", redis_url=broker.url)
    try:
        stack.start()
        with stack.client() as api:
            trial_id, run_id = start_run_and_wait_for_pose(api, session)
            broker.stop()
            t0 = time.monotonic()
            time.sleep(2.0)
            broker.start()
            return finish(api, stack, run_id, trial_id, t0)
    finally:
        stack.stop()
        broker.stop()


@contextmanager
def tiny_disk(mount: Path, size_mb: int) -> Iterator[Path]:
    mount.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_mb}m", "tmpfs", str(mount)], check=True
    )
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def disk_full(tmp: Path, session: Path) -> dict[str, Any]:
    if os.geteuid() != 0:
        return {"skipped": "needs root to mount a tmpfs for the artifact store"}
    with tiny_disk(tmp / "tiny", 24) as store:
        stack = ServeStack(tmp / "disk-stack", artifacts_dir=store / "artifacts")
        try:
            stack.start()
            with stack.client() as api:
                _, _, trial_id = new_trial(api, session, upload=False)
                free = os.statvfs(store).f_bavail * os.statvfs(store).f_frsize
                filler = store / "filler"
                filler.write_bytes(b"\0" * max(0, free - 64 * 1024))
                clip = video(session, "cam0")
                refused = httpx.put(
                    f"{stack.base_url}/api/v1/trials/{trial_id}/uploads/cam0",
                    files={"file": ("v.mp4", clip.read_bytes(), "application/octet-stream")},
                    headers={"Authorization": f"Bearer {stack.token()}"},
                    timeout=60,
                )
                partials = [str(p) for p in store.rglob(".*.part")]
                rows = api.request("GET", f"/trials/{trial_id}/uploads").json()["count"]
                filler.unlink()
                t0 = time.monotonic()
                for camera in CAMERAS:
                    api.upload(trial_id, camera, video(session, camera))
                run_id = api.process_trial(trial_id)["id"]
                result = finish(api, stack, run_id, trial_id, t0)
                return {
                    **result,
                    "refused_status": refused.status_code,
                    "refused_message": refused.json()["detail"]["message"],
                    "partial_files": partials,
                    "upload_rows_after_refusal": rows,
                    "store": "tmpfs of 24 MiB, filled to 64 KiB free",
                }
        finally:
            stack.stop()


def hostile_corpus(stack: ServeStack, session: Path) -> dict[str, Any]:
    with stack.client() as api:
        subject_id, session_id, trial_id = new_trial(api, session, upload=False)
        calibration = api.request("GET", f"/sessions/{session_id}").json()["calibration"]
    ids = Ids(subject_id, session_id, trial_id, calibration)
    corpus = cases(ids)
    server_errors, unexpected = 0, []
    with httpx.Client(base_url=stack.base_url, timeout=60) as client:
        for case in corpus:
            response = client.request(case.method, case.path, **request_args(case, stack.token()))
            server_errors += response.status_code >= 500
            if response.status_code not in case.expected:
                unexpected.append({"case": case.name, "status": response.status_code})
    return {"cases": len(corpus), "server_errors_5xx": server_errors, "unexpected": unexpected}


def _guarded(name: str, results: dict[str, Any], measure: Callable[[], dict[str, Any]]) -> None:
    try:
        results[name] = measure()
    except Exception as exc:  # noqa: BLE001 (reported as this fault's result; the rest go on)
        results[name] = {"error": f"{type(exc).__name__}: {exc}"[:500]}


def run(workdir: Path, only: tuple[str, ...] = (), redis_url: str | None = None) -> dict[str, Any]:
    """Every fault (or those in `only`) and the hostile corpus; the JSON report.
    `redis_url`: the Redis of `redis_worker_kill9` (default: a private redis-server)."""
    workdir.mkdir(parents=True, exist_ok=True)
    session = scene(workdir / "scene")
    wanted = set(only) or {
        "no_fault",
        "worker_kill9",
        "redis_worker_kill9",
        "pool_child_kill9",
        "api_kill_mid_upload",
        "broker_restart",
        "disk_full",
        "hostile_inputs",
        "big_bodies",
    }
    results: dict[str, Any] = {}
    stack = ServeStack(workdir / "embedded")
    try:
        stack.start()
        on_stack: dict[str, Callable[[], dict[str, Any]]] = {
            "no_fault": lambda: baseline(stack, session),
            "hostile_inputs": lambda: hostile_corpus(stack, session),
            "big_bodies": lambda: big_bodies(stack),
            "worker_kill9": lambda: worker_kill(stack, session, child=False),
            "pool_child_kill9": lambda: worker_kill(stack, session, child=True),
            "api_kill_mid_upload": lambda: api_kill_mid_upload(stack, session),
        }
        for name, measure in on_stack.items():
            if name in wanted:
                _guarded(name, results, measure)
    finally:
        stack.stop()
    if "redis_worker_kill9" in wanted:
        _guarded(
            "redis_worker_kill9",
            results,
            lambda: redis_worker_kill(workdir / "redis-kill", session, redis_url),
        )
    if "broker_restart" in wanted:
        _guarded("broker_restart", results, lambda: broker_restart(workdir / "broker", session))
    if "disk_full" in wanted:
        _guarded("disk_full", results, lambda: disk_full(workdir / "disk", session))
    return results
