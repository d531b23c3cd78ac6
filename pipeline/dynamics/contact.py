"""Foot-ground contact for tracking simulations: smooth Hunt-Crossley spheres on each foot.

As opencap-processing does (utilsProcessing.generateModelWithContacts): six spheres per foot,
four on the calcaneus and two on the toes, at locations set on a reference foot scaled by
0.913924 and moved with the subject's foot scale (the feet's geometry scale factors, which the
ScaleTool sets) in x and z, not y, so that the spheres stay at the sole's height. Each sphere
pushes on one ground half-space, the floor, through a ``SmoothSphereHalfSpaceForce``; its
smooth (differentiable) contact law is what lets a gradient-based optimizer find stance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import opensim as osim

from pipeline.errors import DynamicsError
from pipeline.stage_configs import DynamicsConfig

SIDES: tuple[str, ...] = ("r", "l")
#: The reference foot's uniform scale, at which the locations below were set.
REFERENCE_FOOT_SCALE = 0.913924
#: Our own names: some models (Pose2Sim's) already carry inert "floor"/"s1_r" geometry.
FLOOR_NAME = "dynamics_floor"
SPHERE_PREFIX = "dynamics_"
FORCE_PREFIX = "contact_"


@dataclass(frozen=True)
class SphereSite:
    """A sphere on the right foot (the left mirrors z): ``body`` is "calcn" or "toes";
    ``location_m`` is in that body's frame, on the reference foot."""

    name: str
    body: str
    location_m: tuple[float, float, float]


#: opencap-processing's reference spheres (heel, lateral and medial forefoot, midfoot, toes).
REFERENCE_SITES: tuple[SphereSite, ...] = (
    SphereSite("s1", "calcn", (0.0019011578840796601, -0.01, -0.00382630379623308)),
    SphereSite("s2", "calcn", (0.14838639994206301, -0.01, -0.028713422052654002)),
    SphereSite("s3", "calcn", (0.13300117060705099, -0.01, 0.051636247344956601)),
    SphereSite("s4", "calcn", (0.066234666199163503, -0.01, 0.026364160674169801)),
    SphereSite("s5", "toes", (0.059999999999999998, -0.01, -0.018760308461917698)),
    SphereSite("s6", "toes", (0.044999999999999998, -0.01, 0.061856956754965199)),
)


@dataclass(frozen=True)
class FootContact:
    """Where the contact went: per side ("r"/"l"), the absolute paths of its forces."""

    force_paths: dict[str, tuple[str, ...]]
    floor_height_m: float


def foot_scale(model: osim.Model, body_name: str) -> np.ndarray:
    """``(3,)`` scale of a foot body, read from its first attached geometry."""
    if not model.getBodySet().contains(body_name):
        raise DynamicsError(f"the model has no body {body_name!r}; contact needs calcn and toes")
    body = model.getBodySet().get(body_name)
    if body.getPropertyByName("attached_geometry").size() == 0:
        raise DynamicsError(
            f"{body_name} has no attached geometry to read the subject's foot scale from; "
            "use the scaled model as the ScaleTool wrote it"
        )
    return np.array(body.get_attached_geometry(0).get_scale_factors().to_numpy(), dtype=float)


def sphere_location(site: SphereSite, side: str, scale: np.ndarray) -> np.ndarray:
    """``(3,)`` location on the subject's foot: x and z scaled, y (the sole) kept."""
    location = np.array(site.location_m, dtype=float)
    factors = scale / REFERENCE_FOOT_SCALE
    location[0] *= factors[0]
    location[2] *= factors[2]
    if side == "l":
        location[2] = -location[2]
    return location


def add_foot_contact(model: osim.Model, config: DynamicsConfig) -> FootContact:
    """Add the floor and 2 x 6 contact spheres with their forces to ``model`` (in place).

    The floor is a half-space whose surface is the plane y = ``config.floor_height_m`` of
    ground (0 for "auto", which :func:`floor_for_body_weight` then places), facing +y (the
    half-space's own normal is -x, hence the -90 deg about z)."""
    if model.getContactGeometrySet().contains(FLOOR_NAME):
        raise DynamicsError(f"the model already has a contact geometry named {FLOOR_NAME!r}")
    ground = model.getGround()
    height = 0.0 if config.floor_height_m == "auto" else float(config.floor_height_m)
    floor = osim.ContactHalfSpace(
        osim.Vec3(0.0, height, 0.0),
        osim.Vec3(0.0, 0.0, -math.pi / 2),
        ground,
        FLOOR_NAME,
    )
    model.addContactGeometry(floor)
    paths: dict[str, tuple[str, ...]] = {}
    for side in SIDES:
        names = []
        for site in REFERENCE_SITES:
            body_name = f"{site.body}_{side}"
            location = sphere_location(site, side, foot_scale(model, body_name))
            body = model.getBodySet().get(body_name)
            sphere = osim.ContactSphere(
                config.contact_sphere_radius_m,
                osim.Vec3(*location),
                body,
                f"{SPHERE_PREFIX}{site.name}_{side}",
            )
            model.addContactGeometry(sphere)
            force = osim.SmoothSphereHalfSpaceForce(
                f"{FORCE_PREFIX}{site.name}_{side}", sphere, floor
            )
            force.set_stiffness(config.contact_stiffness_n_per_m)
            force.set_dissipation(config.contact_dissipation_s_per_m)
            force.set_static_friction(config.static_friction)
            force.set_dynamic_friction(config.dynamic_friction)
            force.set_viscous_friction(config.viscous_friction)
            force.set_transition_velocity(config.transition_velocity_m_s)
            model.addForce(force)
            names.append(f"/forceset/{force.getName()}")
        paths[side] = tuple(names)
    model.finalizeConnections()
    return FootContact(force_paths=paths, floor_height_m=height)


def contact_force_paths(model: osim.Model) -> dict[str, tuple[str, ...]]:
    """The contact forces :func:`add_foot_contact` put on ``model``, per side."""
    forces = model.getForceSet()
    paths: dict[str, list[str]] = {side: [] for side in SIDES}
    for i in range(forces.getSize()):
        name = forces.get(i).getName()
        if forces.get(i).getConcreteClassName() != "SmoothSphereHalfSpaceForce":
            continue
        if name.startswith(FORCE_PREFIX) and name[-2:] in ("_r", "_l"):
            paths[name[-1]].append(f"/forceset/{name}")
    if not all(paths.values()):
        raise DynamicsError("the model has no foot contact on both feet; add_foot_contact first")
    return {side: tuple(p) for side, p in paths.items()}


def move_floor(model: osim.Model, contact: FootContact, height_m: float) -> FootContact:
    """Put the floor's surface at y = ``height_m`` (re-initialises the model's system)."""
    floor = osim.ContactHalfSpace.safeDownCast(model.getContactGeometrySet().get(FLOOR_NAME))
    floor.set_location(osim.Vec3(0.0, height_m, 0.0))
    model.finalizeConnections()
    model.initSystem()
    return FootContact(force_paths=contact.force_paths, floor_height_m=height_m)


def floor_for_body_weight(
    model: osim.Model,
    contact: FootContact,
    reference: osim.TimeSeriesTable,
    window_s: tuple[float, float],
    vertical: str = "pelvis_ty",
) -> float:
    """The floor height (m) at which the reference kinematics, unchanged, get on average the
    vertical ground force their centre of mass needs over the window, m (g + dv_com / T).

    Markers put the model's feet a few millimetres to centimetres off the real floor (shoes,
    skin, the model's foot), and the spheres need ~1-2 cm of penetration to carry body weight;
    a floor set by hand leaves the solve to lift or sink the whole body. Raising the floor by d
    is the same as lowering the body by d, so the body's ``vertical`` coordinate is shifted."""
    if not model.getCoordinateSet().contains(vertical):
        raise DynamicsError(
            f"the model has no {vertical!r} to place the floor by; set floor_height_m"
        )
    coordinate = model.getCoordinateSet().get(vertical)
    times = np.array(reference.getIndependentColumn(), dtype=float)
    inside = (times >= window_s[0] - 1e-9) & (times <= window_s[1] + 1e-9)
    if inside.sum() < 3:
        raise DynamicsError("the window holds under 3 frames of kinematics to place the floor by")
    trajectory = osim.StatesTrajectory.createFromStatesTable(model, reference, True, True, False)
    states = [trajectory.get(int(i)) for i in np.flatnonzero(inside)]
    base = np.array([coordinate.getValue(s) for s in states])
    forces = [
        osim.SmoothSphereHalfSpaceForce.safeDownCast(model.getComponent(path))
        for side in SIDES
        for path in contact.force_paths[side]
    ]
    mass = model.getTotalMass(states[0])
    gravity = -model.getGravity().get(1)
    for s in (states[0], states[-1]):
        model.realizeVelocity(s)
    v0, v1 = (model.calcMassCenterVelocity(s).get(1) for s in (states[0], states[-1]))
    t = times[inside]
    target = mass * (gravity + (v1 - v0) / (t[-1] - t[0]))
    floor0 = contact.floor_height_m

    def mean_force(raise_m: float) -> float:
        total = np.empty(len(states))
        for k, s in enumerate(states):
            coordinate.setValue(s, float(base[k] - raise_m), False)
            model.realizeVelocity(s)
            total[k] = sum(f.getRecordValues(s).get(1) for f in forces)
        return float(np.trapezoid(total, t) / (t[-1] - t[0]))

    low, high = -0.2, 0.2  # metres: the force grows monotonically as the floor rises
    if not mean_force(low) < target < mean_force(high):
        raise DynamicsError("no floor height within 20 cm gives the kinematics body weight")
    for _ in range(40):  # bisection to ~1e-13 m
        middle = 0.5 * (low + high)
        low, high = (middle, high) if mean_force(middle) < target else (low, middle)
    return floor0 + 0.5 * (low + high)
