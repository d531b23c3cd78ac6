"""The bounds and descriptions of the run config's fields, by key path: :data:`LIMITS` is the
one place a field's bounds are written. `pipeline.config` checks values against them, the API's
overrides schema and the CLI's help text show them (docs/configuration.md is generated from
them)."""

from __future__ import annotations

from typing import NamedTuple

from pipeline.stage_configs import MAX_TASK_WEIGHT


class Limits(NamedTuple):
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    description: str | None = None

    def text(self) -> str:
        bounds = [
            f"{op} {v:g}"
            for op, v in (("<", self.lt), ("<=", self.le), (">", self.gt), (">=", self.ge))
            if v is not None
        ]
        return " and ".join(reversed(bounds))

    def check(self, value: float) -> bool:
        return not (
            (self.gt is not None and not value > self.gt)
            or (self.ge is not None and not value >= self.ge)
            or (self.lt is not None and not value < self.lt)
            or (self.le is not None and not value <= self.le)
        )


#: The one place a field's bounds are written (by key path); the API's schema and the CLI's
#: help text read them from here.
LIMITS: dict[str, Limits] = {
    "pose.model": Limits(
        description="'auto' (the registered pose model; with several, the manifest's "
        "default_pose), a registered pose model's name, or 'stub' (the colored-disk detector "
        "for synthetic test videos)"
    ),
    "selection.cameras": Limits(description="a subset of the calibration's cameras"),
    "sync.max_lag_frames": Limits(ge=1, le=10_000),
    "sync.coarse_step_frames": Limits(ge=1, le=1000),
    "sync.coarse_frames": Limits(ge=1, le=100_000),
    "sync.coarse_keypoints": Limits(ge=1, le=1000),
    "sync.coarse_tolerance": Limits(ge=1, le=100),
    "sync.max_candidates": Limits(ge=1, le=100),
    "sync.clear_margin": Limits(ge=1, le=100),
    "sync.min_confidence": Limits(ge=0, le=1),
    "sync.min_overlap_frames": Limits(ge=3, le=100_000),
    "sync.min_peak_correlation": Limits(ge=-1, le=1),
    "sync.min_peak_margin": Limits(ge=0, le=2),
    "sync.min_motion": Limits(
        ge=0,
        le=10,
        description="the least spread (std) of a camera's keypoint speed, in body sizes per "
        "frame summed over the keypoints, for the cameras to be synchronized",
    ),
    "calibration.refine": Limits(
        description="'auto' refines the cameras' extrinsics from the subject when a camera "
        "reprojects trigger_ratio times worse than the others; 'on' always; 'off' never"
    ),
    "calibration.trigger_ratio": Limits(
        ge=1, le=100, description="how many times worse a camera's pairs must reproject"
    ),
    "calibration.move": Limits(
        description="which cameras refinement may move: 'outliers' (the others hold the "
        "world frame) or 'all'"
    ),
    "calibration.max_views": Limits(
        ge=100, le=1_000_000, description="views (camera x keypoint) refined on, at most"
    ),
    "calibration.loss_px": Limits(
        gt=0, le=1000, description="the robust loss's scale (px at 1920x1080)"
    ),
    "calibration.prior_mm": Limits(
        gt=0, le=100_000, description="how far from its calibration a camera costs one view"
    ),
    "calibration.prior_deg": Limits(
        gt=0, le=180, description="how far from its calibration a camera turned costs one view"
    ),
    "triangulation.min_confidence": Limits(ge=0, le=1),
    "triangulation.max_reproj_px": Limits(gt=0, le=10_000),
    "triangulation.views.error_multiple": Limits(gt=0, le=1000),
    "triangulation.views.outlier_ratio": Limits(gt=0, le=1000),
    "triangulation.views.max_flagged_gap_s": Limits(ge=0, le=60),
    "triangulation.views.left_right.min_gain": Limits(
        ge=1, le=100, description="how many times better a left/right swap must agree"
    ),
    "triangulation.views.left_right.min_gain_px": Limits(
        ge=0, le=1000, description="and by how many pixels"
    ),
    "triangulation.views.left_right.passes": Limits(ge=1, le=100),
    "filter.cutoff_hz": Limits(gt=0, le=500, description="Butterworth low-pass cutoff (Hz)"),
    "filter.order": Limits(ge=2, le=16),
    "filter.max_gap_s": Limits(ge=0, le=60),
    "enhancer.model": Limits(
        description="'auto' (the measured default for the pose layout) or a registered "
        "enhancer (`markerflow models list`)"
    ),
    "enhancer.max_gap_s": Limits(ge=0, le=60),
    "enhancer.min_valid_frames": Limits(ge=1, le=100_000),
    "enhancer.intra_op_threads": Limits(ge=1, le=256),
    "scaling.min_factor": Limits(
        gt=0, le=10, description="the smallest plausible scale factor; below max_factor"
    ),
    "scaling.max_factor": Limits(
        gt=0, le=10, description="the largest plausible scale factor; above min_factor"
    ),
    "scaling.max_left_right_mismatch": Limits(ge=0, le=10),
    "scaling.max_height_mismatch": Limits(ge=0, le=10),
    "scaling.static_window.window_s": Limits(gt=0, le=600),
    "scaling.static_window.min_window_s": Limits(
        gt=0, le=600, description="the shortest still window tried; at most window_s"
    ),
    "scaling.static_window.window_step_s": Limits(
        gt=0, le=60, description="how much shorter each next window tried is"
    ),
    "scaling.static_window.start_threshold_mm": Limits(
        gt=0, le=1000, description="the first stillness threshold tried; at most max_threshold_mm"
    ),
    "scaling.static_window.threshold_step_mm": Limits(
        gt=0, le=1000, description="how much the threshold grows at each try"
    ),
    "scaling.static_window.max_threshold_mm": Limits(
        gt=0, le=1000, description="the largest stillness threshold tried"
    ),
    "scaling.static_window.min_marker_fraction": Limits(ge=0, le=1),
    "scaling.static_window.min_frames": Limits(ge=1, le=100_000),
    "scaling.static_window.smoothing_cutoff_hz": Limits(gt=0, le=500),
    "uncertainty.mode": Limits(description="'auto' states a per-DOF interval; 'off' skips it"),
    "uncertainty.samples": Limits(ge=0, le=64, description="resampled 2D-noise re-solves"),
    "uncertainty.ik_budget": Limits(
        gt=0, le=20, description="the re-solves' IK frames, as a multiple of the trial's own"
    ),
    "uncertainty.poorly_observed_deg": Limits(gt=0, le=180),
    "uncertainty.seed": Limits(ge=0, le=2**31 - 1),
    "dynamics.mode": Limits(
        description="'torque' estimates ground reaction forces and joint moments by tracking "
        "the IK with Moco; 'off' skips it ('muscle' is not built yet)"
    ),
    "dynamics.window_start_s": Limits(ge=0, description="seconds, or 'auto': the IK's start"),
    "dynamics.window_end_s": Limits(
        gt=0, description="seconds, or 'auto': max_window_s after the start, within the IK"
    ),
    "dynamics.max_window_s": Limits(gt=0, le=30),
    "dynamics.padding_s": Limits(ge=0, le=1),
    "dynamics.mesh_intervals": Limits(ge=2, le=1000),
    "dynamics.max_iterations": Limits(ge=1, le=100_000),
    "dynamics.convergence_tolerance": Limits(gt=0, le=1),
    "dynamics.constraint_tolerance": Limits(gt=0, le=1),
    "dynamics.coordinate_filter_hz": Limits(gt=0, le=100),
    "dynamics.tracking_weight": Limits(ge=0, le=1e6),
    "dynamics.effort_weight": Limits(ge=0, le=1e6),
    "dynamics.reserve_optimal_force_nm": Limits(gt=0, le=1e5),
    "dynamics.residual_optimal_force": Limits(ge=0, le=1e5),
    "dynamics.floor_height_m": Limits(
        ge=-2, le=2, description="metres in the model's ground frame, or 'auto'"
    ),
    "dynamics.belt_speed_m_s": Limits(ge=-10, le=10, description="treadmill belt, along +x"),
    "dynamics.contact_sphere_radius_m": Limits(gt=0, le=0.2),
    "dynamics.contact_stiffness_n_per_m": Limits(gt=0, le=1e9),
    "dynamics.contact_dissipation_s_per_m": Limits(ge=0, le=100),
    "dynamics.static_friction": Limits(ge=0, le=5),
    "dynamics.dynamic_friction": Limits(ge=0, le=5),
    "dynamics.viscous_friction": Limits(ge=0, le=5),
    "dynamics.transition_velocity_m_s": Limits(gt=0, le=10),
    "dynamics.solver_threads": Limits(ge=1, le=64),
    "dynamics.welded_joints": Limits(description="joint names; those the model lacks are ignored"),
    "ik.accuracy": Limits(gt=0, le=1),
    "ik.task_weights": Limits(
        description="[name, weight] pairs overriding the IK setup's weights; each weight "
        f">= 0 and <= {MAX_TASK_WEIGHT:g} (0: off)"
    ),
    "ik.min_markers_per_frame": Limits(ge=1, le=1000),
}
