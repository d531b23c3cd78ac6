"""Each body's pose in ground per frame of an IK result, computed by OpenSim on the scaled
model, and the meshes hung on each body: what a viewer needs to play the skeleton
(``kinematics_bodies.json``, docs/formats.md), as OpenCap's visualizer JSON holds it.

One model, one State: per frame the coordinates are set, the State realized to Position, and
each body's ``getTransformInGround`` read. Nothing here re-derives the kinematic chain.
"""

from __future__ import annotations

import contextlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import opensim as osim

from pipeline.errors import InverseKinematicsError
from pipeline.io.atomic import write_text_atomic
from pipeline.opensim.model import load_model
from pipeline.opensim.setup import opensim_log
from pipeline.trajectories import Coordinates

BODIES_FILE: Final[str] = "kinematics_bodies.json"
SCHEMA: Final[int] = 1
FRAME: Final[str] = "Y up, metres; quaternions [x, y, z, w]"
#: Decimals kept in the JSON: 1 um, and 1e-7 of a unit quaternion (~1e-5 deg).
TRANSLATION_DECIMALS: Final[int] = 6
QUATERNION_DECIMALS: Final[int] = 7
_ROTATIONAL = 1  # opensim.Coordinate.Rotational


@dataclass(frozen=True)
class MeshGeometry:
    """A mesh on a body: its file in the model, its scale factors and the pose of the frame it
    hangs on in the body's frame (identity when it hangs on the body itself)."""

    mesh: str
    scale: tuple[float, float, float]
    offset_translation: tuple[float, float, float]
    offset_quaternion: tuple[float, float, float, float]

    @property
    def asset(self) -> str:
        """The converted mesh's name (models registry ``opensim-geometry``; GET /geometry/)."""
        return Path(self.mesh).stem + ".glb"


@dataclass(frozen=True)
class BodyTransforms:
    """``translations`` ``(T, B, 3)`` (m) and ``quaternions`` ``(T, B, 4)`` ([x, y, z, w],
    each body's continuous in sign over time) of each body's frame in ground at ``times``
    ``(T,)`` (s); NaN on frames whose coordinates are not all finite. ``geometry[b]`` are the
    meshes of ``bodies[b]``."""

    model: str
    bodies: tuple[str, ...]
    geometry: tuple[tuple[MeshGeometry, ...], ...]
    times: np.ndarray
    translations: np.ndarray
    quaternions: np.ndarray


def body_transforms(
    model_path: Path | str, coords: Coordinates, log_path: Path | None = None
) -> BodyTransforms:
    """Body poses of ``model_path`` at every frame of ``coords`` (degrees for rotational
    coordinates, metres otherwise, as kinematics.mot has them); coordinates ``coords`` does
    not name keep their defaults. OpenSim's log goes to ``log_path`` (appended) if given."""
    model_path = Path(model_path)
    log_to = opensim_log(log_path, append=True) if log_path else contextlib.nullcontext()
    with log_to:
        model = load_model(model_path)
        state = model.initSystem()
    cset = model.getCoordinateSet()
    unknown = [n for n in coords.names if not cset.contains(n)]
    if unknown:
        raise InverseKinematicsError(
            f"the kinematics name coordinates {unknown} that {model_path.name} does not have; "
            "were they solved on another model?"
        )
    columns = [cset.get(n) for n in coords.names]
    to_si = np.array([c.getMotionType() == _ROTATIONAL for c in columns])
    values = np.where(to_si, np.radians(coords.values), coords.values)
    meshes = _meshes_by_body(model)
    frames = _frames_with_geometry(model, meshes)
    n_t, n_b = values.shape[0], len(frames)
    translations = np.full((n_t, n_b, 3), np.nan)
    quaternions = np.full((n_t, n_b, 4), np.nan)
    for t, row in enumerate(values):
        if not np.isfinite(row).all():
            continue
        for coord, v in zip(columns, row.tolist(), strict=True):
            coord.setValue(state, v, False)
        model.realizePosition(state)
        for b, frame in enumerate(frames):
            pose = frame.getTransformInGround(state)
            translations[t, b] = pose.p().to_numpy()
            quaternions[t, b] = _xyzw(pose.R().convertRotationToQuaternion())
    return BodyTransforms(
        model=model_path.name,
        bodies=tuple(f.getName() for f in frames),
        geometry=tuple(tuple(meshes.get(f.getName(), ())) for f in frames),
        times=coords.times.copy(),
        translations=translations,
        quaternions=continuous_sign(quaternions),
    )


def _frames_with_geometry(
    model: osim.Model, meshes: dict[str, list[MeshGeometry]]
) -> list[osim.PhysicalFrame]:
    """Every body, in the model's order; ground first when a mesh hangs on it."""
    frames: list[osim.PhysicalFrame] = list(model.getBodySet())
    if meshes.get(model.getGround().getName()):
        frames.insert(0, model.getGround())
    return frames


def _meshes_by_body(model: osim.Model) -> dict[str, list[MeshGeometry]]:
    """Each Mesh component, in component order, under the name of the body (or ground) its
    frame is fixed to, with that frame's pose in the body (a PhysicalOffsetFrame's)."""
    out: dict[str, list[MeshGeometry]] = {}
    for component in model.getComponentsList():
        mesh = osim.Mesh.safeDownCast(component)
        if mesh is None:
            continue
        frame = mesh.getFrame()
        offset = frame.findTransformInBaseFrame()
        q = _xyzw(offset.R().convertRotationToQuaternion())
        out.setdefault(frame.findBaseFrame().getName(), []).append(
            MeshGeometry(
                mesh=mesh.get_mesh_file(),
                scale=_triple(mesh.get_scale_factors().to_numpy()),
                offset_translation=_triple(offset.p().to_numpy()),
                offset_quaternion=(q[0], q[1], q[2], q[3]),
            )
        )
    return out


def _xyzw(q: osim.Quaternion) -> list[float]:
    """SimTK's [w, x, y, z] as [x, y, z, w] (three.js and glTF order)."""
    return [q.get(1), q.get(2), q.get(3), q.get(0)]


def _triple(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def continuous_sign(quaternions: np.ndarray) -> np.ndarray:
    """``(T, B, 4)`` with each frame's quaternion negated where that brings it nearer the last
    finite frame's (q and -q are one rotation), so a viewer may interpolate linearly."""
    out = quaternions.copy()
    previous = np.full(out.shape[1:], np.nan)
    for t in range(out.shape[0]):
        flip = np.einsum("bi,bi->b", out[t], previous) < 0  # False where either is NaN
        out[t, flip] *= -1
        seen = np.isfinite(out[t, :, 0])
        previous[seen] = out[t, seen]
    return out


def bodies_document(transforms: BodyTransforms, rate_hz: float) -> dict[str, Any]:
    """The ``kinematics_bodies.json`` document (schema 1): flat per-frame arrays per body,
    ``null`` in the slots of a frame with no pose."""
    return {
        "schema": SCHEMA,
        "model": transforms.model,
        "rate_hz": float(rate_hz),
        "times": np.round(transforms.times, 6).tolist(),
        "frame": FRAME,
        "bodies": [
            {
                "name": name,
                "geometry": [_geometry_doc(g) for g in transforms.geometry[b]],
                "translation": _flat(transforms.translations[:, b], TRANSLATION_DECIMALS),
                "quaternion": _flat(transforms.quaternions[:, b], QUATERNION_DECIMALS),
            }
            for b, name in enumerate(transforms.bodies)
        ],
    }


def _geometry_doc(g: MeshGeometry) -> dict[str, Any]:
    return {
        "mesh": g.mesh,
        "asset": g.asset,
        "scale": [round(s, 9) for s in g.scale],
        "offset": {
            "translation": [round(x, TRANSLATION_DECIMALS) for x in g.offset_translation],
            "quaternion": [round(x, QUATERNION_DECIMALS) for x in g.offset_quaternion],
        },
    }


def _flat(values: np.ndarray, decimals: int) -> list[float | None]:
    flat = np.round(values, decimals).ravel()
    return [None if np.isnan(v) else v for v in flat.tolist()]


def write_body_transforms(path: Path | str, transforms: BodyTransforms, rate_hz: float) -> Path:
    """Write :func:`bodies_document` as compact JSON, atomically."""
    doc = bodies_document(transforms, rate_hz)
    return write_text_atomic(Path(path), json.dumps(doc, separators=(",", ":")) + "\n")
