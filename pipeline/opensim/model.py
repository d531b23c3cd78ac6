"""The OpenSim model itself: the generic Pose2Sim model's name and stature, loading, adding
markers, uniform scaling, forward kinematics, the trimmed copy IK runs on, default poses and
the stature a scaled model implies.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import opensim as osim

from pipeline.errors import ModelAssetError, ScalingError
from pipeline.trajectories import Coordinates, MarkerTrajectories

#: The generic model every marker set scales: Pose2Sim's "simple" model (Rajagopal / Lai-Uhlrich).
MODEL_NAME: Final[str] = "pose2sim-simple"
MODEL_FILE: Final[str] = "Model_Pose2Sim_simple.osim"
#: Standing height of the generic model, the 170 cm / 75 kg adult Rajagopal et al. built it
#: for, and what the model itself gives: in the neutral pose with the lowest foot-sole point on
#: the floor, the eyes (Markers_Coco133 REye/LEye) are 1.587 m up, and eye height is 0.936 of
#: stature (Drillis & Contini 1966): 1.696 m; the knee centre (0.483 m = 0.285 H) gives
#: 1.696 m and the shoulders (1.395 m = 0.818 H, Winter 2009) 1.706 m.
#: tests/pipeline/synthetic/test_subjects.py re-derives it from the model.
GENERIC_HEIGHT_M: Final[float] = 1.70
EYE_HEIGHT_FRACTION: Final[float] = 0.936
_ROTATIONAL = 1  # opensim.Coordinate.Rotational


def load_model(path: Path | str) -> osim.Model:
    try:
        model = osim.Model(str(path))
    except RuntimeError as exc:
        raise ModelAssetError(f"cannot load the OpenSim model {path}: {exc}") from exc
    model.finalizeConnections()
    return model


def add_markers(model: osim.Model, *marker_files: Path) -> osim.Model:
    """Append the markers of each file, skipping names already on the model."""
    markers = model.updMarkerSet()
    for f in marker_files:
        extra = osim.MarkerSet(str(f))
        for i in range(extra.getSize()):
            if not markers.contains(extra.get(i).getName()):
                markers.cloneAndAppend(extra.get(i))
    model.finalizeConnections()
    return model


def scale_uniformly(model: osim.Model, factor: float) -> osim.Model:
    """Scale every body (and the markers on it) by ``factor``; mass distribution kept."""
    state = model.initSystem()
    scales = osim.ScaleSet()
    for body in model.getBodySet():
        scale = osim.Scale()
        scale.setSegmentName(body.getName())
        scale.setScaleFactors(osim.Vec3(factor))
        scale.setApply(True)
        scales.cloneAndAppend(scale)
    model.scale(state, scales, True, -1.0)
    return model


def marker_positions(
    model: osim.Model, coords: Coordinates, names: Iterable[str], rate_hz: float
) -> MarkerTrajectories:
    """Forward kinematics: ``(T, M, 3)`` ground positions of ``names`` for each frame of
    ``coords`` (degrees/metres); coordinates not in ``coords`` keep their defaults."""
    names = tuple(names)
    state = model.initSystem()
    cset = model.getCoordinateSet()
    columns = [(cset.get(n), cset.get(n).getMotionType() == _ROTATIONAL) for n in coords.names]
    markers = [model.getMarkerSet().get(n) for n in names]
    out = np.empty((coords.values.shape[0], len(names), 3))
    for t, row in enumerate(coords.values):
        for (coord, rotational), v in zip(columns, row, strict=True):
            coord.setValue(state, float(np.radians(v) if rotational else v), False)
        model.realizePosition(state)
        for k, marker in enumerate(markers):
            out[t, k] = marker.getLocationInGround(state).to_numpy()
    return MarkerTrajectories(names, out, rate_hz, coords.times.copy())


@dataclass(frozen=True)
class IKModelTrim:
    """What :func:`trim_for_ik` took out; removed coordinates keep their defaults (mot units)."""

    removed_bodies: tuple[str, ...]
    removed_coordinates: tuple[tuple[str, float], ...]


def trim_for_ik(
    model: osim.Model, used_markers: Iterable[str], prune: bool = True, unclamp: bool = True
) -> IKModelTrim:
    """Make ``model`` (an in-memory copy) ready for fast, unbiased IK.

    * With ``unclamp``, unclamp every coordinate: OpenSim's bounded solver biases even interior
      solutions (0.6 deg on exact markers), and lying or rolling needs pelvis angles past 90 deg.
    * With ``prune``: drop forces, contact and display geometry, and repeatedly remove leaf
      bodies carrying no used marker (hands, head, toes for the LSTM set) with their joints;
      they cannot change the marker cost, and fewer bodies and free coordinates make each
      frame cheaper. Locking such coordinates instead is slower: locks are constraints.
      Models with constraints are not pruned, since a constraint may reference a body.
    """
    if unclamp:
        for coord in model.updCoordinateSet():
            coord.set_clamped(False)
    if not prune:
        return IKModelTrim((), ())
    model.updForceSet().clearAndDestroy()
    model.updContactGeometrySet().clearAndDestroy()
    for body in model.updBodySet():
        body.updPropertyByName("attached_geometry").clear()
    if model.getConstraintSet().getSize():
        return IKModelTrim((), ())
    markers = model.getMarkerSet()
    keep = {_base(markers.get(n).getParentFrame()) for n in used_markers}
    removed_bodies: list[str] = []
    removed_coords: list[tuple[str, float]] = []
    while True:
        joints = model.getJointSet()
        parents = {_base(joints.get(i).getParentFrame()) for i in range(joints.getSize())}
        leaves = [
            i
            for i in range(joints.getSize())
            if _base(joints.get(i).getChildFrame()) not in parents | keep
        ]
        if not leaves:
            break
        for i in reversed(leaves):
            joint = model.getJointSet().get(i)
            body = _base(joint.getChildFrame())
            for k in range(joint.numCoordinates()):
                c = joint.get_coordinates(k)
                rotational = c.getMotionType() == _ROTATIONAL
                value = c.getDefaultValue()
                removed_coords.append(
                    (c.getName(), float(np.degrees(value) if rotational else value))
                )
            _remove_markers_on(model, body)
            model.updJointSet().remove(i)
            model.updBodySet().remove(model.getBodySet().getIndex(body))
            removed_bodies.append(body)
        model.finalizeConnections()
    return IKModelTrim(tuple(removed_bodies), tuple(removed_coords))


def _base(frame: osim.Frame) -> str:
    return frame.findBaseFrame().getName()


def _remove_markers_on(model: osim.Model, body: str) -> None:
    markers = model.updMarkerSet()
    for k in reversed(range(markers.getSize())):
        if _base(markers.get(k).getParentFrame()) == body:
            markers.remove(k)


def set_default_pose(model: osim.Model, pose: Coordinates | osim.Model) -> osim.Model:
    """Set ``model``'s default coordinate values from the first frame of ``pose`` (deg/m), or
    from another model's defaults."""
    cset = model.updCoordinateSet()
    if isinstance(pose, osim.Model):
        for c in pose.getCoordinateSet():
            if cset.contains(c.getName()):
                cset.get(c.getName()).setDefaultValue(c.getDefaultValue())
        return model
    for name, value in zip(pose.names, pose.values[0], strict=True):
        if cset.contains(name):
            c = cset.get(name)
            v = float(np.radians(value) if c.getMotionType() == _ROTATIONAL else value)
            c.setDefaultValue(min(max(v, c.getRangeMin()), c.getRangeMax()))  # IK is unclamped
    return model


def standing_height_m(scaled: osim.Model, generic: osim.Model, generic_height_m: float) -> float:
    """Stature implied by ``scaled``: ``generic_height_m`` times the ratio of the two models'
    head-above-feet heights in their default (standing) pose."""
    return generic_height_m * _head_above_feet_m(scaled) / _head_above_feet_m(generic)


def _head_above_feet_m(model: osim.Model) -> float:
    state = model.initSystem()
    model.realizePosition(state)
    bodies = model.getBodySet()
    feet = [n for n in ("calcn_r", "calcn_l", "toes_r", "toes_l") if bodies.contains(n)]
    if not bodies.contains("head") or not feet:
        raise ScalingError(f"model {model.getName()} has no head or feet to measure its height")
    top = bodies.get("head").getPositionInGround(state)[1]
    return float(top - min(bodies.get(n).getPositionInGround(state)[1] for n in feet))
