"""Builders the API tests share: accounts with tokens, calibrations, tiny real videos, and
a thin client wrapper that creates subjects, sessions and trials through the API."""

from __future__ import annotations

import io
import json
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from fastapi.testclient import TestClient
from httpx import Response

from pipeline.camera import Camera, cameras_to_dict
from services.db import accounts, capture
from services.db.engine import session_scope
from services.db.enums import TrialStatus, UploadKind
from services.db.tables import Trial

API = "/api/v1"
CAMERAS = ("cam0", "cam1")


def calibration_doc(names: tuple[str, ...] = CAMERAS) -> dict[str, Any]:
    K = np.array([[500.0, 0, 32], [0, 500.0, 24], [0, 0, 1]])
    cameras = [
        Camera(name, K, np.zeros(5), (64, 48), np.eye(3), np.array([0.1 * i, 0.0, 3.0]))
        for i, name in enumerate(names)
    ]
    return cameras_to_dict(cameras)


def video_bytes(directory: Path, *, frames: int = 10, fps: float = 10.0) -> bytes:
    """A real 64x48 MP4 (mp4v) of `frames` frames."""
    path = directory / f"{uuid.uuid4().hex}.mp4"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (64, 48))
    assert writer.isOpened()
    for i in range(frames):
        writer.write(np.full((48, 64, 3), (i * 20) % 256, dtype=np.uint8))
    writer.release()
    data = path.read_bytes()
    path.unlink()
    return data


def _halpe_frames(frames: int) -> np.ndarray:
    rng = np.random.default_rng(frames)
    xy = rng.uniform(5, 45, (frames, 26, 2))
    return np.concatenate([xy, np.full((frames, 26, 1), 0.9)], axis=2)


def keypoints_npz_bytes(*, frames: int = 5, fps: float | None = 30.0) -> bytes:
    """A real keypoint NPZ (HALPE-26, `frames` frames) as an upload carries it."""
    buffer = io.BytesIO()
    extra = {} if fps is None else {"fps": np.float64(fps)}
    np.savez(buffer, keypoints=_halpe_frames(frames), layout=np.str_("halpe-26"), **extra)
    return buffer.getvalue()


def keypoints_zip_bytes(*, frames: int = 5, folder: str = "cam0_json") -> bytes:
    """A real zip of one camera's OpenPose JSON folder (HALPE-26, Pose2Sim's names)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for t, kp in enumerate(_halpe_frames(frames)):
            doc = {"people": [{"pose_keypoints_2d": kp.ravel().tolist()}]}
            zf.writestr(f"{folder}/Trial_cam_01.{t:05d}.json", json.dumps(doc))
    return buffer.getvalue()


def stored_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*") if p.is_file())


@dataclass(frozen=True)
class Account:
    id: int
    token: str
    is_admin: bool

    @property
    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"}


class Api:
    def __init__(self, client: TestClient, database_url: str) -> None:
        self.client = client
        self.database_url = database_url

    def account(self, *, admin: bool = False) -> Account:
        with session_scope(self.database_url) as db:
            user, issued = accounts.create_user_with_token(
                db, email=f"u-{uuid.uuid4().hex[:12]}@example.org", is_admin=admin
            )
            return Account(user.id, issued.plaintext, admin)

    def ok(self, response: Response, code: int = 200) -> Any:
        assert response.status_code == code, response.text
        return response.json() if response.content else None

    def subject(self, who: Account, **fields: Any) -> dict[str, Any]:
        body = {"name": "S01", "height_m": 1.75, "mass_kg": 70.0, **fields}
        return self.ok(self.client.post(f"{API}/subjects", json=body, headers=who.headers), 201)

    def session(self, who: Account, *, calibration: dict[str, Any] | None = None) -> dict[str, Any]:
        subject = self.subject(who)
        body = {
            "subject_id": subject["id"],
            "calibration": calibration if calibration is not None else calibration_doc(),
        }
        return self.ok(self.client.post(f"{API}/sessions", json=body, headers=who.headers), 201)

    def trial(
        self, who: Account, session_id: int, *, name: str = "walk", kind: str = "dynamic"
    ) -> dict[str, Any]:
        body = {"session_id": session_id, "name": name, "kind": kind}
        return self.ok(self.client.post(f"{API}/trials", json=body, headers=who.headers), 201)

    def upload(
        self,
        who: Account,
        trial_id: int,
        camera: str,
        content: bytes,
        *,
        filename: str = "video.mp4",
        kind: str | None = None,
    ) -> Response:
        data = {"kind": kind} if kind is not None else None
        return self.client.put(
            f"{API}/trials/{trial_id}/uploads/{camera}",
            files={"file": (filename, content, "application/octet-stream")},
            data=data,
            headers=who.headers,
        )

    def uploaded_trial(self, who: Account, session_id: int, *, name: str = "walk") -> int:
        """A trial whose every camera has an upload row (no files: for processing tests)."""
        trial_id = self.trial(who, session_id, name=name)["id"]
        with session_scope(self.database_url) as db:
            trial = db.get_one(Trial, trial_id)
            for camera in CAMERAS:
                capture.add_upload(
                    db,
                    trial,
                    camera=camera,
                    kind=UploadKind.KEYPOINTS,
                    filename=f"{camera}.npz",
                    storage_key=f"sessions/{session_id}/trials/{trial_id}/uploads/{camera}.npz",
                    size_bytes=1,
                    sha256="0" * 64,
                )
            capture.set_trial_status(db, trial, TrialStatus.UPLOADED)
        return trial_id
