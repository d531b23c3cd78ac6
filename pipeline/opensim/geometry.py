"""The OpenSim model's bone meshes as GLB, converted once, when `markerflow models fetch`
installs them (registry entry ``opensim-geometry``), for the dashboard's skeleton.

Each ``.vtp`` is read by simbody (``opensim.PolygonalMesh``): its points, its normals and its
polygons (fanned into triangles). The GLB (glTF 2.0 binary; Y up, metres, as OpenSim) is
written by trimesh with the points and normals as they are, in the same order, so the GLB has
the VTP's vertex count. The output is deterministic for a trimesh version: each GLB's sha256
is in the manifest (``converted``) and checked before it is renamed into place.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import opensim as osim
import trimesh

from models.registry import ModelEntry, ModelFile, sha256_of
from pipeline.errors import ModelAssetError

GEOMETRY_MODEL: Final[str] = "opensim-geometry"


@dataclass(frozen=True)
class Mesh:
    """``vertices`` ``(V, 3)`` (m), ``faces`` ``(F, 3)`` vertex indices, ``normals``
    ``(V, 3)`` or None when the file has none."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None


def read_vtp(path: Path) -> Mesh:
    """A VTK PolyData file's points, triangles (polygons fanned) and per-point normals."""
    mesh = osim.PolygonalMesh()
    try:
        mesh.loadFile(str(path))
    except RuntimeError as exc:
        raise ModelAssetError(f"cannot read the mesh {path}: {exc}") from exc
    n = mesh.getNumVertices()
    if n == 0 or mesh.getNumFaces() == 0:
        raise ModelAssetError(f"the mesh {path} has no vertices or no faces")
    vertices = np.array([mesh.getVertexPosition(i).to_numpy() for i in range(n)])
    faces = []
    for f in range(mesh.getNumFaces()):
        corners = [mesh.getFaceVertex(f, k) for k in range(mesh.getNumVerticesForFace(f))]
        faces += [(corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)]
    normals = None
    if mesh.hasNormalsAtVertices():
        normals = np.array([mesh.getVertexNormal(i).to_numpy() for i in range(n)])
    return Mesh(vertices, np.array(faces, dtype=np.int64), normals)


def glb_bytes(mesh: Mesh, name: str) -> bytes:
    """The mesh as a one-node GLB with positions, normals and uint32 indices."""
    tri = trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_normals=mesh.normals, process=False)
    scene = trimesh.Scene()
    scene.add_geometry(tri, geom_name=name, node_name=name)
    return scene.export(file_type="glb", include_normals=True)


def source_of(model: ModelEntry, converted: ModelFile) -> ModelFile:
    """The installed file a GLB is made from: the one with the same stem."""
    stem = Path(converted.path).stem
    for f in model.files:
        if Path(f.path).stem == stem:
            return f
    raise ModelAssetError(f"{model.name}: no source file for {converted.path}")


def needs_conversion(model: ModelEntry) -> bool:
    return bool(model.converted) and bool(model.verify_converted())


def install_converted(model: ModelEntry) -> list[Path]:
    """Convert each (installed, checked) VTP of ``model`` to its GLB; each is checked against
    its manifest sha256, then renamed into place."""
    written = []
    for out in model.converted:
        src = source_of(model, out)
        data = glb_bytes(read_vtp(model.file(src.path)), Path(out.path).stem)
        dest = model.directory() / out.path
        tmp = dest.with_name(dest.name + ".part")
        tmp.write_bytes(data)
        digest = sha256_of(tmp)
        if digest != out.sha256:
            tmp.unlink()
            raise ModelAssetError(
                f"{model.name}/{out.path}: the converted mesh has sha256 {digest}, not the "
                f"registry's {out.sha256}; is trimesh the version pyproject.toml pins "
                f"(installed: {trimesh.__version__})?"
            )
        tmp.replace(dest)
        written.append(dest)
    return written
