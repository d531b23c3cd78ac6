"""The dynamics step's config: free of numpy and OpenSim, like pipeline.stage_configs, which it
is meant to join (the run config's ``dynamics`` section).

The contact follows opencap-processing (utilsProcessing.generateModelWithContacts): 6 spheres
per foot of 32 mm, stiffness 1e6 N/m, dissipation 2 s/m, friction 0.8/0.8/0.5, transition
velocity 0.2 m/s. The filter and weights were set on bench dynamics (OpenSim's Gait10dof18musc
walk, one cycle, 50 mesh intervals): opencap's walking 6 Hz gave a vertical-GRF RMSE of
13.2 %BW at effort weight 0.1, 10.1 at 2-3; 12 Hz gave 11.7 at 0.1, 10.0 at 1, 8.6 at 2, 8.7 at
3 and 16.1 at 10 (too smooth); 15 Hz at 3, 8.6. 100 mesh intervals were no better (9.7 at 12 Hz,
effort 3) and 30 did not converge in 1000 iterations. Tuned on the right foot's cycle; the left
foot's, held out, gives 12.4 %BW with these defaults (11.6-12.3 at effort 1-3 or 100 intervals).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipeline.errors import DynamicsError

DynamicsMode = Literal["off", "torque", "muscle"]
DYNAMICS_MODES: tuple[str, ...] = ("off", "torque", "muscle")
#: A window bound in seconds, or "auto": the IK's own start/end (capped by ``max_window_s``).
WindowBound = float | Literal["auto"]


@dataclass(frozen=True)
class DynamicsConfig:
    """``mode`` "off" skips the step; "torque" drives every joint with a coordinate actuator
    (``reserve_optimal_force_nm`` per unit control) and lets only foot-ground contact hold the
    body up, unless ``residual_optimal_force`` > 0 adds pelvis residuals; "muscle" is not built
    yet. The tracked window is ``window_start_s``..``window_end_s`` (or "auto"), solved on
    ``mesh_intervals`` Hermite-Simpson intervals, with ``padding_s`` more on each side where the
    kinematics allow (solved, not reported). ``tracking_weight`` weighs the coordinate
    (value and speed) tracking, ``effort_weight`` the squared actuator controls.
    ``floor_height_m`` is the floor's height in the model's ground frame, or "auto": where the
    tracked kinematics get body weight on average (pipeline.dynamics.contact); ``belt_speed_m_s``,
    for treadmill trials, is the belt's speed along +x in the direction of walking (the
    kinematics are moved into the belt's frame, where the stance foot stands still)."""

    mode: DynamicsMode = "off"
    window_start_s: WindowBound = "auto"
    window_end_s: WindowBound = "auto"
    max_window_s: float = 2.0
    padding_s: float = 0.1
    mesh_intervals: int = 50
    max_iterations: int = 1000
    convergence_tolerance: float = 1e-2
    constraint_tolerance: float = 1e-3
    coordinate_filter_hz: float = 12.0
    tracking_weight: float = 10.0
    effort_weight: float = 2.0
    reserve_optimal_force_nm: float = 150.0
    residual_optimal_force: float = 0.0
    floor_height_m: float | Literal["auto"] = "auto"
    belt_speed_m_s: float = 0.0
    contact_sphere_radius_m: float = 0.032
    contact_stiffness_n_per_m: float = 1e6
    contact_dissipation_s_per_m: float = 2.0
    static_friction: float = 0.8
    dynamic_friction: float = 0.8
    viscous_friction: float = 0.5
    transition_velocity_m_s: float = 0.2
    #: Moco's implicit multibody dynamics (accelerations as variables, inverse dynamics as
    #: constraints) instead of explicit forward dynamics: off, as on the tests' reduced problem
    #: it ran 1000 iterations unconverged where explicit converged in 85.
    implicit_dynamics: bool = False
    #: CasADi threads for the model's function evaluations (1: none in parallel).
    solver_threads: int = 1

    def __post_init__(self) -> None:
        if self.mode not in DYNAMICS_MODES:
            raise DynamicsError(
                f"dynamics.mode must be one of {', '.join(DYNAMICS_MODES)}, got {self.mode!r}"
            )
        for name in ("window_start_s", "window_end_s", "floor_height_m"):
            value = getattr(self, name)
            if value != "auto" and not isinstance(value, int | float):
                raise DynamicsError(f"dynamics.{name} must be a number or 'auto', got {value!r}")
        start, end = self.window_start_s, self.window_end_s
        if start != "auto" and end != "auto" and float(end) <= float(start):
            raise DynamicsError(
                f"dynamics window ends ({end} s) before it starts ({start} s); swap them"
            )
        positive = {
            "max_window_s": self.max_window_s,
            "convergence_tolerance": self.convergence_tolerance,
            "constraint_tolerance": self.constraint_tolerance,
            "coordinate_filter_hz": self.coordinate_filter_hz,
            "reserve_optimal_force_nm": self.reserve_optimal_force_nm,
            "contact_sphere_radius_m": self.contact_sphere_radius_m,
            "contact_stiffness_n_per_m": self.contact_stiffness_n_per_m,
            "transition_velocity_m_s": self.transition_velocity_m_s,
        }
        for name, value in positive.items():
            if not value > 0:
                raise DynamicsError(f"dynamics.{name} must be > 0, got {value}")
        if self.mesh_intervals < 2 or self.max_iterations < 1 or self.solver_threads < 1:
            raise DynamicsError(
                "dynamics.mesh_intervals must be >= 2, max_iterations and solver_threads >= 1"
            )
        weights = (self.tracking_weight, self.effort_weight, self.residual_optimal_force)
        if min(*weights, self.padding_s) < 0:
            raise DynamicsError("dynamics weights, residual force and padding_s must be >= 0")
