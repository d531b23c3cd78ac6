from __future__ import annotations

from datetime import datetime

from services.api.schemas.common import PublicModel
from services.db.enums import ArtifactKind, StepName


class ArtifactPublic(PublicModel):
    id: int
    run_id: int
    step: StepName
    kind: ArtifactKind
    size_bytes: int
    sha256: str
    created_at: datetime
