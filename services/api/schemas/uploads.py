from __future__ import annotations

from datetime import datetime

from services.api.schemas.common import PublicModel
from services.db.enums import UploadKind


class UploadPublic(PublicModel):
    id: int
    trial_id: int
    camera: str
    kind: UploadKind
    filename: str
    size_bytes: int
    sha256: str
    fps: float | None
    frame_count: int | None
    width: int | None
    height: int | None
    created_at: datetime
