"""What a tracking solve gives: ground reaction loads per foot, joint moments, and inverse
dynamics of the IK with those loads.

Files, in OpenSim's layouts (``.mot``/``.sto`` with ``endheader``, N, N·m, m):

* ``<name>_grf.mot``: per foot ``ground_force_{r,l}_v{x,y,z}`` (force on the foot),
  ``ground_force_{r,l}_p{x,y,z}`` (centre of pressure, on the floor) and
  ``ground_torque_{r,l}_{x,y,z}`` (the free moment about the vertical at that point), in the
  kinematics' ground frame; ``<name>_grf.xml`` is the ExternalLoads file that applies them
  to calcn_r / calcn_l, as the lab's force-plate files are applied.
* ``<name>_moments.sto``: the solution's actuator torques, ``<coordinate>_moment``.
* ``<name>_id.sto``: OpenSim's InverseDynamicsTool on the IK with the estimated loads.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from pipeline.dynamics.contact import SIDES
from pipeline.dynamics.tracking import TrackingResult
from pipeline.errors import DynamicsError
from pipeline.io.atomic import atomic_path, write_text_atomic
from pipeline.opensim.setup import opensim_log

#: Under this vertical force (N) a centre of pressure is ill-conditioned: the point stays
#: under the ground origin and the torque carries the whole moment (the wrench is exact).
MIN_COP_FORCE_N = 10.0
FOOT_BODIES = {"r": "calcn_r", "l": "calcn_l"}


@dataclass(frozen=True)
class GroundLoads:
    """Per foot (``SIDES`` order): ``force_n`` ``(T, 2, 3)`` on the foot, ``cop_m``
    ``(T, 2, 3)`` on the floor plane, ``torque_nm`` ``(T, 2, 3)`` about the COP; ground frame."""

    times: np.ndarray
    force_n: np.ndarray
    cop_m: np.ndarray
    torque_nm: np.ndarray

    def labels(self) -> tuple[str, ...]:
        out: list[str] = []
        for side in SIDES:
            out += [f"ground_force_{side}_v{a}" for a in "xyz"]
            out += [f"ground_force_{side}_p{a}" for a in "xyz"]
        for side in SIDES:
            out += [f"ground_torque_{side}_{a}" for a in "xyz"]
        return tuple(out)

    def matrix(self) -> np.ndarray:
        """``(T, 18)`` in :meth:`labels` order."""
        per_side = [np.hstack([self.force_n[:, i], self.cop_m[:, i]]) for i in range(len(SIDES))]
        torques = [self.torque_nm[:, i] for i in range(len(SIDES))]
        return np.hstack(per_side + torques)


def ground_loads(result: TrackingResult) -> GroundLoads:
    """Sum each foot's contact forces (OpenSim's ``createExternalLoadsTableForGait``) and
    re-express the wrench at a centre of pressure on the floor (y = floor height)."""
    # Plain lists, which SWIG converts itself: a StdVectorString proxy failed the overload's
    # type check in a process that had run the C3D tests first (SWIG's shared type tables).
    right, left = (list(result.contact.force_paths[s]) for s in SIDES)
    try:
        table = osim.createExternalLoadsTableForGait(result.model, result.solution, right, left)
    except RuntimeError as exc:
        raise DynamicsError(f"cannot sum the solution's contact forces: {exc}") from exc
    data = table.getMatrix().to_numpy()
    labels = list(table.getColumnLabels())
    times = np.array(table.getIndependentColumn(), dtype=float)
    floor = result.contact.floor_height_m
    # The solve ran in the belt's frame (treadmill); x in it = x in the kinematics' + shift.
    shift = result.belt_speed_m_s * (times - result.reference_start_s)
    n = len(times)
    force = np.zeros((n, len(SIDES), 3))
    cop = np.zeros((n, len(SIDES), 3))
    torque = np.zeros((n, len(SIDES), 3))
    for i, side in enumerate(SIDES):
        f = data[:, [labels.index(f"ground_force_{side}_v{a}") for a in "xyz"]]
        p0 = data[:, [labels.index(f"ground_force_{side}_p{a}") for a in "xyz"]]
        t0 = data[:, [labels.index(f"ground_torque_{side}_{a}") for a in "xyz"]]
        moment = np.cross(p0, f) + t0  # about the origin: independent of the point chosen
        p = np.column_stack([shift, np.full(n, floor), np.zeros(n)])
        loaded = f[:, 1] > MIN_COP_FORCE_N
        # On the plane y = h the moment's x and z parts vanish at this point.
        p[loaded, 0] = (moment[loaded, 2] + floor * f[loaded, 0]) / f[loaded, 1]
        p[loaded, 2] = (floor * f[loaded, 2] - moment[loaded, 0]) / f[loaded, 1]
        torque[:, i] = moment - np.cross(p, f)
        p[:, 0] -= shift
        force[:, i], cop[:, i] = f, p
    if not (np.isfinite(force).all() and np.isfinite(cop).all() and np.isfinite(torque).all()):
        raise DynamicsError("the solution's contact forces are not finite; the solve diverged")
    keep = _inside(times, result.window_s)
    return GroundLoads(times[keep], force[keep], cop[keep], torque[keep])


def _inside(times: np.ndarray, window_s: tuple[float, float]) -> np.ndarray:
    """The mesh times within the reported window (the padding was solved, not reported)."""
    return (times >= window_s[0] - 1e-9) & (times <= window_s[1] + 1e-9)


def write_grf_mot(path: Path | str, loads: GroundLoads, name: str = "estimated_grf") -> Path:
    """The loads as an external-loads ``.mot``; atomically."""
    return _write_table(path, name, loads.times, loads.labels(), loads.matrix())


def write_external_loads_xml(path: Path | str, grf_mot: Path) -> Path:
    """An ExternalLoads file applying ``grf_mot``'s two feet to calcn_r / calcn_l; the data
    file is named relative to the XML (OpenSim resolves it so), so the pair can move."""
    path = Path(path)
    loads = osim.ExternalLoads()
    loads.setName("estimated_grf")
    loads.setDataFileName(os.path.relpath(Path(grf_mot).resolve(), path.resolve().parent))
    for side in SIDES:
        force = osim.ExternalForce()
        force.setName(f"foot_{side}")
        force.set_applied_to_body(FOOT_BODIES[side])
        force.set_force_expressed_in_body("ground")
        force.set_point_expressed_in_body("ground")
        force.set_force_identifier(f"ground_force_{side}_v")
        force.set_point_identifier(f"ground_force_{side}_p")
        force.set_torque_identifier(f"ground_torque_{side}_")
        loads.cloneAndAppend(force)
    with atomic_path(path) as tmp:
        loads.printToXML(str(tmp))
    return path


def solution_moments(result: TrackingResult) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """The actuators' generalized forces over the reported window: times ``(T,)``,
    ``<coordinate>_moment`` names, ``(T, J)`` N·m (control x optimal force)."""
    times = result.solution.getTimeMat()
    names: list[str] = []
    columns: list[np.ndarray] = []
    forces = result.model.getForceSet()
    for i in range(forces.getSize()):
        actuator = osim.CoordinateActuator.safeDownCast(forces.get(i))
        if actuator is None:
            continue
        control = result.solution.getControlMat(actuator.getAbsolutePathString())
        names.append(f"{actuator.get_coordinate()}_moment")
        columns.append(np.asarray(control, dtype=float).ravel() * actuator.getOptimalForce())
    times = np.asarray(times, dtype=float).ravel()
    keep = _inside(times, result.window_s)
    return times[keep], tuple(names), np.column_stack(columns)[keep]


def write_moments_sto(path: Path | str, result: TrackingResult) -> Path:
    times, names, values = solution_moments(result)
    return _write_table(path, "Tracking joint moments", times, names, values)


def run_inverse_dynamics(
    model_path: Path | str,
    ik_mot: Path | str,
    loads_xml: Path | str,
    window_s: tuple[float, float],
    out_path: Path | str,
    filter_hz: float,
) -> Path:
    """OpenSim's InverseDynamicsTool on the IK (muscles excluded) with the estimated loads."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with opensim_log(out.with_suffix(".log")), atomic_path(out) as tmp:
        model = osim.Model(str(model_path))  # kept referenced: the tool does not own it
        tool = osim.InverseDynamicsTool()
        tool.setModel(model)
        tool.setCoordinatesFileName(str(Path(ik_mot).resolve()))
        tool.setExternalLoadsFileName(str(Path(loads_xml).resolve()))
        tool.setLowpassCutoffFrequency(filter_hz)
        tool.setStartTime(window_s[0])
        tool.setEndTime(window_s[1])
        excluded = osim.ArrayStr()
        excluded.append("Muscles")
        tool.setExcludedForces(excluded)
        tool.setResultsDir(str(out.parent.resolve()))
        tool.setOutputGenForceFileName(tmp.name)
        if not tool.run() or not tmp.exists():
            raise DynamicsError(
                f"inverse dynamics with the estimated loads failed; see {out.stem}.log"
            )
    return out


@dataclass(frozen=True)
class LoadsTable:
    """A ``.mot``/``.sto`` of forces and moments as written: no unit conversion (unlike
    pipeline.io.mot, which turns ``inDegrees=no`` angles into degrees)."""

    names: tuple[str, ...]
    times: np.ndarray
    values: np.ndarray

    def column(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}") from None


def read_table(path: Path | str) -> LoadsTable:
    try:
        table = osim.TimeSeriesTable(str(path))
    except RuntimeError as exc:
        raise DynamicsError(f"cannot read {path}: {exc}") from exc
    return LoadsTable(
        names=tuple(table.getColumnLabels()),
        times=np.array(table.getIndependentColumn(), dtype=float),
        values=np.array(table.getMatrix().to_numpy(), dtype=float).reshape(table.getNumRows(), -1),
    )


def _write_table(
    path: Path | str, name: str, times: np.ndarray, labels: tuple[str, ...], values: np.ndarray
) -> Path:
    n_rows, n_cols = values.shape
    lines = [
        name,
        "version=1",
        f"nRows={n_rows}",
        f"nColumns={n_cols + 1}",
        "inDegrees=no",
        "endheader",
        "time\t" + "\t".join(labels),
    ]
    for t, row in zip(times, values, strict=True):
        lines.append(f"{t:.6f}\t" + "\t".join(f"{v:.6f}" for v in row))
    return write_text_atomic(Path(path), "\n".join(lines) + "\n")
