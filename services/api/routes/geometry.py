"""The OpenSim bone meshes as GLB (registry model ``opensim-geometry``, converted by
`markerflow models fetch`), for the dashboard's skeleton: served from our own origin, outside
``/api`` so that it may be cached, and public, since it is the same for everyone and holds
nothing of a user's. ``kinematics_bodies.json`` names them (each geometry's ``asset``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Final

from fastapi import APIRouter, Request, status
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, Response

from models.registry import RegistryError, load_registry
from services.api.errors import ApiError
from services.api.input_policy import echo
from services.api.openapi_doc import ERROR_RESPONSES
from services.api.schemas.common import ErrorBody

router = APIRouter(tags=["geometry"], responses=ERROR_RESPONSES)

GEOMETRY_MODEL: Final = "opensim-geometry"
GLB_MEDIA_TYPE: Final = "model/gltf-binary"
#: The files change only with the registry's geometry version; revalidated by ETag after.
CACHE_CONTROL: Final = "public, max-age=86400"


def installed_mesh(name: str) -> tuple[Path, str]:
    """The installed GLB named ``name`` (its stem) and its manifest sha256; 404 unless the
    registry lists it and it is installed."""
    try:
        model = load_registry().get(GEOMETRY_MODEL, kind="geometry")
        listed = {
            Path(f.path).stem: (model.directory() / f.path, f.sha256) for f in model.converted
        }
    except RegistryError:  # a manifest without the geometry entry lists no mesh
        listed = {}
    if name not in listed:
        raise ApiError(status.HTTP_404_NOT_FOUND, "name", f"no mesh named {echo(name)!r}")
    if not listed[name][0].is_file():
        raise ApiError(
            status.HTTP_404_NOT_FOUND,
            "name",
            f"the mesh {name!r} is not installed; run `markerflow models fetch`",
        )
    return listed[name]


@router.get(
    "/geometry/{name}.glb",
    response_class=FileResponse,
    responses={
        200: {"content": {GLB_MEDIA_TYPE: {}}, "description": "the mesh, as glTF 2.0 binary"},
        304: {"description": "not modified: the If-None-Match ETag (the file's sha256) matches"},
        404: {"model": ErrorBody, "description": "no installed mesh of that name"},
    },
)
def get_geometry(
    request: Request,
    name: Annotated[str, PathParam(description="the mesh's name, e.g. r_pelvis")],
) -> Response:
    """A bone mesh of the OpenSim model as GLB (Y up, metres; positions, normals, indices).
    No authentication: the meshes are public and the same for every user. The ETag is the
    file's sha256 from the model registry (fetch checked the file against it)."""
    path, sha256 = installed_mesh(name)
    headers = {"Cache-Control": CACHE_CONTROL, "ETag": f'"{sha256}"'}
    if headers["ETag"] in request.headers.get("if-none-match", ""):
        return Response(status_code=status.HTTP_304_NOT_MODIFIED, headers=headers)
    return FileResponse(path, media_type=GLB_MEDIA_TYPE, headers=headers)
