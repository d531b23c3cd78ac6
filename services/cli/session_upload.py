"""A session folder (session.json, its calibration and videos) into the service, over REST.

Read with `pipeline.session.load_session`, so the folder means here what it means to
`markerflow process`: a subject height of "auto" becomes null (the run estimates it), the
calibration in any format it takes is sent as the API's camera JSON, and session.json's
`sync` becomes the run override `{"sync": {"method": ...}}`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.camera import cameras_to_dict
from pipeline.errors import SessionError
from pipeline.session import Session, TrialSpec, load_session
from services.client import Client

JSON = dict[str, Any]


@dataclass(frozen=True)
class UploadedSession:
    session: Session
    session_id: int
    #: trial id -> the folder's trial
    trials: dict[int, TrialSpec]

    def overrides(self, **extra: JSON) -> JSON:
        """Run overrides from session.json (its `sync`), then `extra` (e.g. `pose=...`)."""
        body: JSON = {}
        if self.session.sync is not None:
            body["sync"] = {"method": self.session.sync}
        return {**body, **extra}


def upload_session_folder(api: Client, root: Path, subject_name: str) -> UploadedSession:
    """Subject, calibrated session, trials and every camera's video, through the API."""
    session = load_session(root)
    keypoint_trials = [t.name for t in session.trials if t.source_kind != "videos"]
    if keypoint_trials:
        raise SessionError(
            session.root / "session.json",
            [f"trials {keypoint_trials} hold keypoints; this upload takes videos only"],
        )
    subj = session.subject
    subject = api.create_subject(subject_name, subj.height_m, subj.mass_kg, sex=subj.sex)
    made = api.create_session(subject["id"], cameras_to_dict(session.cameras))
    trials: dict[int, TrialSpec] = {}
    for spec in session.trials:
        trial = api.create_trial(made["id"], spec.name, spec.kind)
        for camera, path in spec.sources.items():
            api.upload(trial["id"], camera, path)
        trials[trial["id"]] = spec
    return UploadedSession(session, made["id"], trials)


def process_uploaded(api: Client, uploaded: UploadedSession, overrides: JSON) -> list[JSON]:
    """Queue a run of every trial of the session with these overrides; the queued runs.

    (`Client.process_session` takes the common overrides only; this one takes any.)"""
    path = f"/sessions/{uploaded.session_id}/process"
    return api.request("POST", path, json=overrides).json()["data"]
