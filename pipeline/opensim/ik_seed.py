"""Where IK starts: the root joint (pelvis) placed on the trial's first frame before solving.

OpenSim assembles the first frame of an IK solve from the model's default pose, every later
frame from the previous solution. A subject turned far from the default heading can then
assemble into a wrong local minimum: on a synthetic walk facing 176 deg away, a solve started
there ended 75 mm RMS off (pelvis list 1.2 deg, tilt 0.9 deg, legs compensating) and stayed
there. :func:`seed_root_pose` fits the root body rigidly (Kabsch) to the markers on it and
sets the root joint's defaults to that fit, so the first frame starts near its solution; the
other joints keep their defaults. It is cheap (no OpenSim state) and skips, returning None,
when the root joint is not a ground-to-body CustomJoint of rotations about and translations
along the frame axes, or fewer than 3 non-collinear markers on the root body are seen.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable

import numpy as np
import opensim as osim
from scipy.spatial.transform import Rotation

log = logging.getLogger(__name__)

_AXES = {(1.0, 0.0, 0.0): "X", (0.0, 1.0, 0.0): "Y", (0.0, 0.0, 1.0): "Z"}
#: Second over first singular value of the centred markers below which they are collinear.
_MIN_SPREAD = 0.1


def seed_root_pose(
    model: osim.Model, names: Iterable[str], positions: np.ndarray
) -> dict[str, float] | None:
    """Set the default values of ``model``'s root-joint coordinates (radians/metres) so that
    its root body fits ``positions`` (``(M, 3)`` ground positions, m, NaN where unseen) of
    the markers ``names``; the values set, or None (nothing changed) when it cannot."""
    root = _root_joint(model)
    if root is None:
        log.debug("IK seed: the root joint is not a six-axis CustomJoint, not seeded")
        return None
    joint, rot_axes, trans_axes = root
    body = joint.getChildFrame().findBaseFrame().getName()
    local, seen = [], []
    markers = model.getMarkerSet()
    for name, p in zip(names, positions, strict=True):
        if not (markers.contains(name) and np.isfinite(p).all()):
            continue
        marker = markers.get(name)
        if marker.getParentFrame().findBaseFrame().getName() != body:
            continue
        in_body = marker.getParentFrame().findTransformInBaseFrame()
        local.append(_transform(in_body) @ np.append(marker.get_location().to_numpy(), 1.0))
        seen.append(p)
    if len(seen) < 3:
        log.debug("IK seed: %d marker(s) seen on %s, not seeded", len(seen), body)
        return None
    fit = _kabsch(np.array(local)[:, :3], np.array(seen))
    if fit is None:
        log.debug("IK seed: the markers on %s are collinear, not seeded", body)
        return None
    # ground_X_body = ground_X_parentFrame . joint(q) . childFrame_X_body
    parent = _transform(joint.getParentFrame().findTransformInBaseFrame())
    child = _transform(joint.getChildFrame().findTransformInBaseFrame())
    in_joint = np.linalg.inv(parent) @ fit @ child
    angles = Rotation.from_matrix(in_joint[:3, :3]).as_euler("".join(rot_axes.values()))
    values = dict(zip(rot_axes, (float(a) for a in angles), strict=True))
    values.update({c: float(in_joint["XYZ".index(a), 3]) for c, a in trans_axes.items()})
    cset = model.updCoordinateSet()
    for name, v in values.items():
        cset.get(name).setDefaultValue(v)  # unclamped: IK runs unclamped (trim_for_ik)
    return values


def _root_joint(model: osim.Model) -> tuple[osim.Joint, dict[str, str], dict[str, str]] | None:
    """The ground joint and, per coordinate, its rotation and translation axes ("X"/"Y"/"Z",
    rotations in body-fixed order), if it is the plain six-axis CustomJoint seeding handles."""
    joints = model.getJointSet()
    grounded = [
        joints.get(i)
        for i in range(joints.getSize())
        if joints.get(i).getParentFrame().findBaseFrame().getName() == "ground"
    ]
    if len(grounded) != 1 or grounded[0].getConcreteClassName() != "CustomJoint":
        return None
    joint = grounded[0]
    spatial = osim.CustomJoint.safeDownCast(joint).getSpatialTransform()
    axes: list[tuple[str, str]] = []
    for i in range(6):
        axis = spatial.getTransformAxis(i)
        coords = axis.getCoordinateNamesInArray()
        letter = _AXES.get(tuple(float(round(v, 9)) for v in axis.getAxis().to_numpy()))
        func = osim.LinearFunction.safeDownCast(axis.get_function())
        if coords.getSize() != 1 or letter is None or func is None:
            return None
        if func.getSlope() != 1.0 or func.getIntercept() != 0.0:
            return None
        axes.append((coords.get(0), letter))
    rot, trans = dict(axes[:3]), dict(axes[3:])
    if len(set(rot.values())) != 3 or len(set(trans.values())) != 3:
        return None
    return joint, rot, trans


def _kabsch(local: np.ndarray, ground: np.ndarray) -> np.ndarray | None:
    """4x4 rigid transform taking ``local`` (N, 3) points onto ``ground`` (N, 3), least
    squares; None when the points are collinear."""
    lc, gc = local.mean(axis=0), ground.mean(axis=0)
    spread = np.linalg.svd(local - lc, compute_uv=False)
    if spread[1] < _MIN_SPREAD * spread[0]:
        return None
    u, _, vt = np.linalg.svd((ground - gc).T @ (local - lc))
    d = np.sign(np.linalg.det(u @ vt))  # a rotation, not a reflection
    rot = u @ np.diag([1.0, 1.0, d]) @ vt
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rot, gc - rot @ lc
    return out


def _transform(t: osim.Transform) -> np.ndarray:
    r = t.R().asMat33()
    out = np.eye(4)
    out[:3, :3] = [[r.get(i, k) for k in range(3)] for i in range(3)]
    out[:3, 3] = t.p().to_numpy()
    return out
