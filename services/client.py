"""A small typed client for the markerflow REST API (/api/v1), on httpx.

Used by `markerflow demo --service`, `markerflow batch`, the end-to-end tests and the service
benchmark. Responses are the API's JSON objects as dicts; any 4xx/5xx raises `ApiResponseError`
carrying the API's `field` and `message`.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import httpx

API_PREFIX = "/api/v1"
FINISHED = ("done", "failed")
DOWNLOAD_CHUNK = 1024 * 1024

JSON = dict[str, Any]


class ApiResponseError(Exception):
    """The API answered with an error status; `field` names the offending input (or None)."""

    def __init__(self, status_code: int, field: str | None, message: str) -> None:
        where = f" ({field})" if field else ""
        super().__init__(f"HTTP {status_code}{where}: {message}")
        self.status_code = status_code
        self.field = field
        self.message = message


class RunTimeout(TimeoutError):
    """A run did not finish in time; `run` is its last known state."""

    def __init__(self, run: JSON, timeout_s: float) -> None:
        super().__init__(f"run {run['id']} is still {run['status']} after {timeout_s:g} s")
        self.run = run


def error_from(response: httpx.Response) -> ApiResponseError:
    """The ApiResponseError of an error response: `{"detail": {field, message}}`, FastAPI's
    validation list `{"detail": [{loc, msg}]}`, or plain text."""
    field: str | None = None
    message = response.text.strip() or response.reason_phrase
    try:
        detail = response.json().get("detail")
    except (ValueError, AttributeError):
        detail = None
    if isinstance(detail, dict):
        field = detail.get("field")
        message = str(detail.get("message", message))
    elif isinstance(detail, list) and detail:
        first = detail[0] if isinstance(detail[0], dict) else {}
        loc = [str(p) for p in first.get("loc", []) if p not in ("body", "query", "path")]
        field = ".".join(loc) or None
        message = "; ".join(str(d.get("msg", d)) for d in detail if isinstance(d, dict))
    elif isinstance(detail, str):
        message = detail
    return ApiResponseError(response.status_code, field, message)


def _settings(
    *,
    enhancer: str | None = None,
    cutoff_hz: float | None = None,
    cameras: Iterable[str] | None = None,
    pose: str | None = None,
) -> JSON:
    """Run overrides, nested as the run's config (pipeline.config.RunConfig) is."""
    body: JSON = {}
    if enhancer is not None:
        body["enhancer"] = {"model": enhancer}
    if cutoff_hz is not None:
        body["filter"] = {"cutoff_hz": cutoff_hz}
    if cameras is not None:
        body["selection"] = {"cameras": list(cameras)}
    if pose is not None:
        body["pose"] = {"model": pose}
    return body


class Client:
    """`with Client("http://127.0.0.1:8000", token) as api: api.create_subject(...)`."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        token: str | None = None,
        *,
        timeout_s: float = 60.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.base_url = base_url.rstrip("/")
        self._http = httpx.Client(
            base_url=self.base_url + API_PREFIX,
            headers=headers,
            timeout=timeout_s,
            transport=transport,
        )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # -- plumbing ------------------------------------------------------------------------
    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        response = self._http.request(method, path, **kwargs)
        if response.status_code >= 400:
            raise error_from(response)
        return response

    def _json(self, method: str, path: str, **kwargs: Any) -> Any:
        return self.request(method, path, **kwargs).json()

    def _download(self, path: str, dest: Path) -> Path:
        dest = Path(dest)
        dest.parent.mkdir(parents=True, exist_ok=True)
        with self._http.stream("GET", path) as response:
            if response.status_code >= 400:
                response.read()
                raise error_from(response)
            with open(dest, "wb") as f:
                for chunk in response.iter_bytes(DOWNLOAD_CHUNK):
                    f.write(chunk)
        return dest

    # -- resources -----------------------------------------------------------------------
    def health(self) -> JSON:
        return self._json("GET", "/health")

    def me(self) -> JSON:
        return self._json("GET", "/users/me")

    def create_subject(
        self, name: str, height_m: float | None, mass_kg: float, *, sex: str | None = None
    ) -> JSON:
        """``height_m`` None: the pipeline estimates it from the keypoints."""
        body = {"name": name, "height_m": height_m, "mass_kg": mass_kg, "sex": sex}
        return self._json("POST", "/subjects", json=body)

    def create_session(self, subject_id: int, calibration: Mapping[str, Any] | None) -> JSON:
        body = {"subject_id": subject_id, "calibration": calibration}
        return self._json("POST", "/sessions", json=body)

    def create_trial(self, session_id: int, name: str, kind: str) -> JSON:
        body = {"session_id": session_id, "name": name, "kind": kind}
        return self._json("POST", "/trials", json=body)

    def trial(self, trial_id: int) -> JSON:
        return self._json("GET", f"/trials/{trial_id}")

    def upload(
        self,
        trial_id: int,
        camera: str,
        path: Path,
        *,
        kind: str | None = None,
        filename: str | None = None,
    ) -> JSON:
        """PUT one camera's video or keypoints file, streamed from disk (never read whole)."""
        path = Path(path)
        data = {"kind": kind} if kind is not None else None
        with open(path, "rb") as f:
            files = {"file": (filename or path.name, f, "application/octet-stream")}
            return self._json("PUT", f"/trials/{trial_id}/uploads/{camera}", data=data, files=files)

    def process_trial(self, trial_id: int, **settings: Any) -> JSON:
        return self._json("POST", f"/trials/{trial_id}/process", json=_settings(**settings))

    def process_session(self, session_id: int, **settings: Any) -> list[JSON]:
        page = self._json("POST", f"/sessions/{session_id}/process", json=_settings(**settings))
        return page["data"]

    def run(self, run_id: int) -> JSON:
        return self._json("GET", f"/runs/{run_id}")

    def run_report(self, run_id: int) -> JSON:
        """The finished run's report (pipeline.report's schema)."""
        return self._json("GET", f"/runs/{run_id}/report")

    def trial_runs(self, trial_id: int) -> list[JSON]:
        return self._json("GET", f"/trials/{trial_id}/runs", params={"limit": 100})["data"]

    def wait_run(self, run_id: int, *, timeout_s: float = 600.0, poll_s: float = 0.5) -> JSON:
        """Poll until the run is done or failed; RunTimeout after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while True:
            run = self.run(run_id)
            if run["status"] in FINISHED:
                return run
            if time.monotonic() >= deadline:
                raise RunTimeout(run, timeout_s)
            time.sleep(poll_s)

    def wait_runs(
        self, run_ids: Iterable[int], *, timeout_s: float = 600.0, poll_s: float = 0.5
    ) -> list[JSON]:
        deadline = time.monotonic() + timeout_s
        return [
            self.wait_run(r, timeout_s=max(0.0, deadline - time.monotonic()), poll_s=poll_s)
            for r in run_ids
        ]

    def artifacts(self, run_id: int) -> list[JSON]:
        return self._json("GET", f"/runs/{run_id}/artifacts")["data"]

    def download_artifact(self, artifact_id: int, dest: Path) -> Path:
        return self._download(f"/artifacts/{artifact_id}/download", dest)

    def download_run(self, run_id: int, dest_dir: Path) -> dict[str, Path]:
        """Every artifact of the run into `dest_dir`, as {kind: path} (the latest per kind)."""
        out: dict[str, Path] = {}
        for artifact in self.artifacts(run_id):
            kind = artifact["kind"]
            path = Path(dest_dir) / f"{artifact['id']}_{kind}"
            out[kind] = self.download_artifact(artifact["id"], path)
        return out

    def download_session(self, session_id: int, dest: Path) -> Path:
        return self._download(f"/sessions/{session_id}/download", dest)

    def create_batch(
        self,
        filter: Mapping[str, Any],
        *,
        settings: Mapping[str, Any] | None = None,
        all_users: bool = False,
    ) -> JSON:
        body = {"filter": dict(filter), "settings": dict(settings or {}), "all_users": all_users}
        return self._json("POST", "/batches", json=body)

    def batch(self, batch_id: int) -> JSON:
        return self._json("GET", f"/batches/{batch_id}")
