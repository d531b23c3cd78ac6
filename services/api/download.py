"""A session's results as one zip, laid out like OpenCap's download, streamed as it is built.

The zip is written to an in-memory sink that the response drains after every chunk, so
neither a temporary file nor the whole archive is ever held; sizes are known up front, so
large members get ZIP64 headers.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.db import artifacts
from services.db.enums import ArtifactKind
from services.db.tables import CaptureSession, Trial
from services.storage import CHUNK_BYTES, ArtifactStore

# Where each artifact kind goes; {t} is the trial's file-safe name.
LAYOUT: dict[ArtifactKind, str] = {
    ArtifactKind.MARKERS_TRC: "MarkerData/{t}.trc",
    ArtifactKind.MARKERS_C3D: "MarkerData/{t}.c3d",
    ArtifactKind.KEYPOINTS_TRC: "MarkerData/{t}_keypoints.trc",
    ArtifactKind.SCALED_OSIM: "OpenSimData/Model/{t}_scaled.osim",
    ArtifactKind.KINEMATICS_MOT: "OpenSimData/Kinematics/{t}.mot",
    ArtifactKind.REPORT_JSON: "Reports/{t}_report.json",
    ArtifactKind.UNCERTAINTY_JSON: "Reports/{t}_uncertainty.json",
    # The XML names its .mot as it was written (dynamics_grf.mot, beside it): kept so.
    ArtifactKind.GRF_MOT: "OpenSimData/Dynamics/{t}/dynamics_grf.mot",
    ArtifactKind.GRF_XML: "OpenSimData/Dynamics/{t}/dynamics_grf.xml",
    ArtifactKind.JOINT_MOMENTS_STO: "OpenSimData/Dynamics/{t}/dynamics_moments.sto",
    ArtifactKind.INVERSE_DYNAMICS_STO: "OpenSimData/Dynamics/{t}/dynamics_id.sto",
    ArtifactKind.DYNAMICS_JSON: "Reports/{t}_dynamics.json",
}
CALIBRATION_PATH = "CalibrationData/calibration.json"
MANIFEST_PATH = "manifest.json"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class ZipEntry:
    """A member: from the store (`key`, `size`) or inline bytes (`data`)."""

    path: str
    key: str | None = None
    size: int = 0
    data: bytes | None = None


def safe_name(name: str, fallback: str) -> str:
    """A trial name as one path segment: no separators, no leading dots (zip-slip safe)."""
    cleaned = _UNSAFE.sub("_", name).strip("._")
    return cleaned[:100] or fallback


def session_zip_entries(
    db: Session, store: ArtifactStore, session: CaptureSession
) -> list[ZipEntry]:
    """The members of `session`'s zip, read from the database before streaming starts."""
    trials = list(
        db.scalars(select(Trial).where(Trial.session_id == session.id).order_by(Trial.id))
    )
    entries: list[ZipEntry] = []
    manifest_trials, missing, used = [], [], set()
    for trial in trials:
        stem = safe_name(trial.name, f"trial_{trial.id}")
        if stem in used:
            stem = f"{stem}_{trial.id}"
        used.add(stem)
        files: list[str] = []
        if trial.current_run_id is not None:
            latest = {a.kind: a for a in artifacts.list_artifacts(db, run_id=trial.current_run_id)}
            for kind, pattern in LAYOUT.items():
                artifact = latest.get(kind)
                if artifact is None:
                    continue
                path = pattern.format(t=stem)
                if not store.exists(artifact.storage_key):
                    missing.append(path)
                    continue
                size = store.path_for(artifact.storage_key).stat().st_size
                entries.append(ZipEntry(path, key=artifact.storage_key, size=size))
                files.append(path)
        manifest_trials.append(
            {
                "id": trial.id,
                "name": trial.name,
                "kind": trial.kind.value,
                "status": trial.status.value,
                "run_id": trial.current_run_id,
                "files": files,
            }
        )
    if session.calibration is not None:
        entries.append(
            ZipEntry(CALIBRATION_PATH, data=json.dumps(session.calibration, indent=2).encode())
        )
    manifest = {
        "session_id": session.id,
        "subject_id": session.subject_id,
        "created_at": datetime.now(UTC).isoformat(),
        "trials": manifest_trials,
        "missing": missing,
    }
    entries.append(ZipEntry(MANIFEST_PATH, data=json.dumps(manifest, indent=2).encode()))
    return entries


class _Sink(io.RawIOBase):
    """A write-only, unseekable buffer that the generator empties after each write."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._pos = 0

    def writable(self) -> bool:
        return True

    def write(self, data: bytes) -> int:  # type: ignore[override]
        self._buf.extend(data)
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def take(self) -> bytes:
        data = bytes(self._buf)
        self._buf.clear()
        return data


def stream_zip(store: ArtifactStore, entries: list[ZipEntry]) -> Iterator[bytes]:
    """Yield the zip of `entries` chunk by chunk."""
    sink = _Sink()
    stamp = datetime.now(UTC).timetuple()[:6]
    with zipfile.ZipFile(sink, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for entry in entries:
            info = zipfile.ZipInfo(entry.path, date_time=stamp)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.file_size = entry.size if entry.data is None else len(entry.data)
            with archive.open(info, "w") as member:
                if entry.data is not None:
                    member.write(entry.data)
                elif entry.key is not None:
                    with store.open(entry.key) as source:
                        while chunk := source.read(CHUNK_BYTES):
                            member.write(chunk)
                            if out := sink.take():
                                yield out
            if out := sink.take():
                yield out
    if out := sink.take():
        yield out
