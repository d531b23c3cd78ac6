"""Torque-driven tracking of IK coordinates with OpenSim Moco, the model standing on its feet.

The scaled model gets foot-ground contact (pipeline.dynamics.contact), loses its muscles and
gets a coordinate actuator on every joint coordinate (``ModOpAddReserves``, pelvis skipped): the
pelvis is then moved by the ground only, as in opencap-processing's simulations, so the ground
reaction forces are the contact forces the solve needs to reproduce the kinematics. A
``MocoStudy`` (MocoTrack's problem: a ``MocoStateTrackingGoal`` on the coordinates and their
speeds, low-pass filtered and splined, and a ``MocoControlGoal``) is solved by
``MocoCasADiSolver`` on a fixed number of Hermite-Simpson mesh intervals, from the tracked
motion as first guess. On a treadmill the kinematics are moved into the belt's frame first.
"""

from __future__ import annotations

import ctypes
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from pipeline.dynamics.contact import (
    FootContact,
    add_foot_contact,
    floor_for_body_weight,
    move_floor,
)
from pipeline.errors import DynamicsError
from pipeline.opensim.model import load_model
from pipeline.opensim.setup import opensim_log
from pipeline.stage_configs import DynamicsConfig
from pipeline.trajectories import Coordinates

log = logging.getLogger(__name__)

#: The root joint's coordinates: ground-driven, so never actuated (residuals aside).
PELVIS_PREFIX = "pelvis_"
#: Window ends stay this far inside the reference, where its filtered spline is trustworthy.
EDGE_MARGIN_S = 1e-6
#: Window ends are snapped to this grid (s): binary fractions add and subtract exactly, so
#: Moco's meshes end exactly on the final time (round-off there fails its guess resampling).
TIME_GRID_S = 1 / 1024


@dataclass(frozen=True, eq=False)
class TrackingResult:
    """A converged solve: ``solution`` (states, controls; model units) on ``model`` (the one
    solved, with contact and actuators); ``status`` and ``iterations`` are IPOPT's."""

    status: str
    success: bool
    iterations: int
    solve_s: float
    #: ``window_s`` is the one asked for (outputs cover it); ``solved_window_s`` adds padding.
    window_s: tuple[float, float]
    solved_window_s: tuple[float, float]
    mesh_intervals: int
    solution_path: Path
    solution: osim.MocoSolution
    model: osim.Model
    contact: FootContact
    belt_speed_m_s: float
    #: The time at which the belt's frame and the kinematics' coincide (the IK's start).
    reference_start_s: float


def build_model(
    model_path: Path | str, config: DynamicsConfig, hold: Coordinates | None = None
) -> tuple[osim.Model, FootContact, frozenset[str]]:
    """The scaled model with foot contact, ``welded_joints`` welded (at ``hold``'s mean value
    of their coordinates, else their defaults) and, for ``torque``, joint torques for
    muscles; with the coordinates the welds removed (not tracked)."""
    if config.mode != "torque":
        raise DynamicsError(
            f"dynamics.mode {config.mode!r} has no tracking problem here yet; use 'torque'"
        )
    model = load_model(model_path)
    contact = add_foot_contact(model, config)
    joints = model.getJointSet()
    welds = [
        name
        for name in config.welded_joints
        if joints.contains(name) and joints.get(name).numCoordinates() > 0
    ]
    removed = frozenset(
        joints.get(n).get_coordinates(i).getName()
        for n in welds
        for i in range(joints.get(n).numCoordinates())
    )
    if hold is not None:
        _hold_at_mean(model, hold, removed)
    try:
        processor = osim.ModelProcessor(model)
        if welds:
            # Plain list: SWIG converts it (a StdVectorString proxy can fail its type check).
            processor.append(osim.ModOpReplaceJointsWithWelds(list(welds)))
        processor.append(osim.ModOpRemoveMuscles())
        # Unbounded controls: the effort goal, not a bound, keeps the torques physiological.
        processor.append(osim.ModOpAddReserves(config.reserve_optimal_force_nm, np.inf, True, True))
        if config.residual_optimal_force > 0:
            processor.append(
                osim.ModOpAddResiduals(
                    config.residual_optimal_force, config.residual_optimal_force, np.inf
                )
            )
        processed = processor.process()
    except RuntimeError as exc:
        raise DynamicsError(f"cannot prepare {model_path} for tracking: {exc}") from exc
    processed.initSystem()
    return processed, contact, removed


def reference_table(
    model: osim.Model, coords: Coordinates, belt_speed_m_s: float = 0.0
) -> osim.TimeSeriesTable:
    """IK coordinates (degrees/metres) as a states table in model units under absolute
    state names; on a treadmill, pelvis_tx moved into the belt's frame (+ speed x time),
    where dynamics are the same (an inertial frame) and the stance foot stands still."""
    coord_set = model.getCoordinateSet()
    missing = [n for n in coords.names if not coord_set.contains(n)]
    if missing:
        raise DynamicsError(f"the IK has coordinates the model lacks: {', '.join(missing)}")
    values = coords.values.astype(float).copy()
    labels = []
    for j, name in enumerate(coords.names):
        coordinate = coord_set.get(name)
        if coordinate.getMotionType() == osim.Coordinate.Rotational:
            values[:, j] = np.radians(values[:, j])
        if name == f"{PELVIS_PREFIX}tx":
            values[:, j] += belt_speed_m_s * (coords.times - coords.times[0])
        labels.append(f"{coordinate.getAbsolutePathString()}/value")
    if not np.isfinite(values).all():
        raise DynamicsError("the IK coordinates have gaps (NaN); fill them before dynamics")
    table = osim.TimeSeriesTable()
    table.setColumnLabels(labels)
    table.addTableMetaDataString("inDegrees", "no")
    for t, row in zip(coords.times, values, strict=True):
        table.appendRow(float(t), osim.RowVector(row.tolist()))
    return table


def resolve_window(
    times: np.ndarray, config: DynamicsConfig
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The reported window and the solved one (``padding_s`` wider on each side where the IK
    allows: a solve's first and last nodes are poorly held by the dynamics), in seconds."""
    first, last = float(times[0]), float(times[-1])
    start = first if config.window_start_s == "auto" else float(config.window_start_s)
    if config.window_end_s == "auto":
        end = min(last, start + config.max_window_s)
    else:
        end = float(config.window_end_s)
    if start < first - EDGE_MARGIN_S or end > last + EDGE_MARGIN_S or end <= start:
        raise DynamicsError(
            f"dynamics window {start:.3f}-{end:.3f} s is not inside the IK's "
            f"{first:.3f}-{last:.3f} s; set dynamics.window_start_s/window_end_s"
        )
    window = (_on_grid(max(start, first), math.ceil), _on_grid(min(end, last), math.floor))
    solved = (
        _on_grid(max(start - config.padding_s, first), math.ceil),
        _on_grid(min(end + config.padding_s, last), math.floor),
    )
    return window, solved


def _hold_at_mean(model: osim.Model, coords: Coordinates, names: frozenset[str]) -> None:
    """A welded joint keeps its coordinates' default values: set them to the motion's mean."""
    coord_set = model.getCoordinateSet()
    for j, name in enumerate(coords.names):
        if name not in names:
            continue
        mean = float(np.nanmean(coords.values[:, j]))
        coordinate = coord_set.get(name)
        if coordinate.getMotionType() == osim.Coordinate.Rotational:
            mean = math.radians(mean)
        # IK may leave a coordinate outside its range (unclamped); a default may not be.
        lo, hi = coordinate.getRangeMin(), coordinate.getRangeMax()
        coordinate.setDefaultValue(min(max(mean, lo), hi))


def _without(coords: Coordinates, names: frozenset[str]) -> Coordinates:
    keep = [j for j, n in enumerate(coords.names) if n not in names]
    return Coordinates(tuple(coords.names[j] for j in keep), coords.values[:, keep], coords.times)


def _on_grid(t: float, rounding: Callable[[float], int]) -> float:
    return rounding(t / TIME_GRID_S) * TIME_GRID_S


def track(
    model_path: Path | str,
    coords: Coordinates,
    config: DynamicsConfig,
    out_dir: Path | str,
    name: str = "trial",
) -> TrackingResult:
    """Solve the tracking problem; write ``<name>_solution.sto``, OpenSim's log
    ``<name>_moco.log`` and IPOPT's ``<name>_ipopt.log``. An unconverged solve raises
    DynamicsError with IPOPT's status (its last iterate goes to ``<name>_unconverged.sto``)."""
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    model_path = Path(model_path).resolve()
    log_path = out / f"{name}_moco.log"
    ipopt_path = out / f"{name}_ipopt.log"
    with opensim_log(log_path):
        # Moco puts a stop-file ("delete_this_to_stop_optimization...") in the working
        # directory; opensim_log restores the directory afterwards.
        os.chdir(out)
        window, solved = resolve_window(coords.times, config)
        inside = (coords.times >= solved[0] - EDGE_MARGIN_S) & (coords.times <= solved[1])
        held = Coordinates(coords.names, coords.values[inside], coords.times[inside])
        model, contact, welded = build_model(model_path, config, held)
        reference = tracked_reference(model, _without(coords, welded), config)
        if config.floor_height_m == "auto":
            height = floor_for_body_weight(model, contact, reference, window)
            contact = move_floor(model, contact, height)
        study = _study(model, reference, solved, config)
        start = time.perf_counter()
        try:
            with _stdout_to(ipopt_path):
                solution = study.solve()
        except RuntimeError as exc:
            raise DynamicsError(f"the Moco solve could not run: {exc}") from exc
        seconds = time.perf_counter() - start
    success = solution.success()
    solution.unseal()  # a failed solution is sealed; its status and iterations are still told
    status = solution.getStatus()
    iterations = int(solution.getNumIterations())
    solution_path = out / f"{name}_solution.sto"
    if not success:
        solution.write(str(out / f"{name}_unconverged.sto"))
        raise DynamicsError(
            f"the tracking solve did not converge: IPOPT status {status} after {iterations} "
            f"iterations ({seconds:.0f} s, {config.mesh_intervals} mesh intervals, solved "
            f"{solved[0]:.2f}-{solved[1]:.2f} s); see {ipopt_path.name}. Raise "
            "dynamics.max_iterations, loosen convergence_tolerance or shorten the window"
        )
    solution.write(str(solution_path))
    log.info("dynamics: %s in %d iterations, %.1f s", status, iterations, seconds)
    return TrackingResult(
        status=status,
        success=True,
        iterations=iterations,
        solve_s=seconds,
        window_s=window,
        solved_window_s=solved,
        mesh_intervals=config.mesh_intervals,
        solution_path=solution_path,
        solution=solution,
        model=model,
        contact=contact,
        belt_speed_m_s=config.belt_speed_m_s,
        reference_start_s=float(coords.times[0]),
    )


@contextmanager
def _stdout_to(path: Path) -> Iterator[None]:
    """IPOPT prints its iterations with C's printf: point file descriptor 1 at ``path``."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        os.dup2(target, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(target)


def tracked_reference(
    model: osim.Model, coords: Coordinates, config: DynamicsConfig
) -> osim.TimeSeriesTable:
    """The tracked states: coordinates low-pass filtered, with their splines' derivatives as
    speeds (model units, absolute state names)."""
    processor = osim.TableProcessor(reference_table(model, coords, config.belt_speed_m_s))
    processor.append(osim.TabOpLowPassFilter(config.coordinate_filter_hz))
    processor.append(osim.TabOpAppendCoordinateValueDerivativesAsSpeeds())
    try:
        return processor.process(model)
    except RuntimeError as exc:
        raise DynamicsError(f"cannot filter the IK coordinates for tracking: {exc}") from exc


def _study(
    model: osim.Model,
    reference: osim.TimeSeriesTable,
    window: tuple[float, float],
    config: DynamicsConfig,
) -> osim.MocoStudy:
    """A MocoStudy tracking coordinate values and speeds (MocoTrack's problem, set up here so
    that the solver's mode and guess are ours to choose)."""
    study = osim.MocoStudy()
    study.setName("dynamics")
    problem = study.updProblem()
    problem.setModelAsCopy(model)
    problem.setTimeBounds(window[0], window[1])
    tracking = osim.MocoStateTrackingGoal("state_tracking", config.tracking_weight)
    tracking.setReference(osim.TableProcessor(reference))
    tracking.setAllowUnusedReferences(True)
    problem.addGoal(tracking)
    if config.effort_weight > 0:
        problem.addGoal(osim.MocoControlGoal("control_effort", config.effort_weight))
    solver = study.initCasADiSolver()
    solver.set_num_mesh_intervals(config.mesh_intervals)
    solver.set_multibody_dynamics_mode("implicit" if config.implicit_dynamics else "explicit")
    solver.set_optim_convergence_tolerance(config.convergence_tolerance)
    solver.set_optim_constraint_tolerance(config.constraint_tolerance)
    solver.set_optim_max_iterations(config.max_iterations)
    solver.set_parallel(config.solver_threads if config.solver_threads > 1 else 0)
    # As MocoTrack does: finite differences on a detected sparsity pattern (the default
    # differentiates the whole dense Jacobian, ~5x slower per iteration here).
    solver.set_optim_sparsity_detection("random")
    solver.set_optim_finite_difference_scheme("forward")
    # Start from the tracked motion itself (zero controls): a feasible-looking first guess.
    guess = solver.createGuess()
    guess.insertStatesTrajectory(reference, True)
    if config.implicit_dynamics:
        guess.generateAccelerationsFromSpeeds()
    solver.setGuess(guess)
    return study
