"""Artifacts: the files a run's steps wrote, listed per run and downloaded one by one."""

from __future__ import annotations

from fastapi import APIRouter, Request, status
from fastapi.responses import FileResponse

from services.api.deps import DbSessionDep, OwnedArtifact, OwnedRun, StoreDep, db_call
from services.api.errors import ApiError
from services.api.schemas.artifacts import ArtifactPublic
from services.api.schemas.common import Page
from services.db import artifacts
from services.db.tables import Artifact

router = APIRouter(tags=["artifacts"])

MEDIA_TYPES = {
    ".json": "application/json",
    ".osim": "application/xml",
    ".trc": "text/plain",
    ".mot": "text/plain",
    ".sto": "text/plain",
}


@router.get("/runs/{run_id}/artifacts", response_model=Page[ArtifactPublic])
async def list_run_artifacts(
    request: Request, run: OwnedRun, db: DbSessionDep
) -> Page[ArtifactPublic]:
    rows = await db_call(request, artifacts.list_artifacts, db, run_id=run.id)
    data = [ArtifactPublic.model_validate(a) for a in rows]
    return Page(data=data, count=len(data))


@router.get("/artifacts/{artifact_id}", response_model=ArtifactPublic)
async def read_artifact(artifact: OwnedArtifact) -> Artifact:
    return artifact


@router.get(
    "/artifacts/{artifact_id}/download",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def download_artifact(artifact: OwnedArtifact, store: StoreDep) -> FileResponse:
    """The file itself, streamed from the store."""
    path = store.path_for(artifact.storage_key)
    if not path.is_file():
        raise ApiError(
            status.HTTP_404_NOT_FOUND, "artifact_id", f"artifact {artifact.id}'s file is missing"
        )
    # e.g. sessions/1/trials/2/runs/3/cam0/keypoints_2d.npz -> run3_cam0_keypoints_2d.npz
    name = artifact.storage_key.split(f"/runs/{artifact.run_id}/", 1)[-1].replace("/", "_")
    return FileResponse(
        path,
        media_type=MEDIA_TYPES.get(path.suffix, "application/octet-stream"),
        filename=f"run{artifact.run_id}_{name}",
    )
