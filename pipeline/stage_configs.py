"""The stages' own configs, in one module free of numpy, scipy, OpenSim and onnxruntime, so
the API can build its run-overrides schema (and the CLI its options) without loading them.
Each stage's module uses its config from here; pipeline.config gathers them into RunConfig.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Literal

from pipeline.errors import (
    DynamicsError,
    FilteringError,
    InverseKinematicsError,
    ScalingError,
    StaticTrialError,
    SyncError,
)

# Gap filling (pipeline.filtering.gaps).

GapMethod = Literal["cubic", "pchip"]


# Camera sync (pipeline.sync.velocity).

#: ``auto``: coarse-to-fine search that tries lag 0 first (cheap when the cameras are in
#: step); ``none``: hardware-synced cameras, every offset 0; ``reprojection``: every lag.
SyncMethod = Literal["auto", "none", "reprojection"]
SYNC_METHODS: tuple[str, ...] = ("auto", "none", "reprojection")


@dataclass(frozen=True)
class SyncConfig:
    """``min_peak_margin``: how far the best correlation peak must beat the next local peak.

    ``method`` picks the calibrated search (:data:`SyncMethod`). ``auto`` scans every
    ``coarse_step_frames``-th lag on ``coarse_frames`` frames and ``coarse_keypoints``
    keypoints, then evaluates in full the ``max_candidates`` coarse lags within
    ``coarse_tolerance`` times the best, and descends to the nearest local minimum.
    """

    max_lag_frames: int = 60
    method: SyncMethod = "auto"
    coarse_step_frames: int = 4
    coarse_frames: int = 40
    coarse_keypoints: int = 10
    coarse_tolerance: float = 1.5
    max_candidates: int = 3
    #: ``auto`` reports ``ambiguous`` when its best rival is within this factor of the winner.
    clear_margin: float = 1.1
    min_confidence: float = 0.3
    min_overlap_frames: int = 30
    min_peak_correlation: float = 0.3
    min_peak_margin: float = 0.05
    min_motion: float = 1e-3

    def __post_init__(self) -> None:
        if self.method not in SYNC_METHODS:
            raise SyncError(f"sync must be one of {', '.join(SYNC_METHODS)}, got {self.method!r}")
        if self.coarse_step_frames < 1 or self.max_candidates < 1:
            raise SyncError("coarse_step_frames and max_candidates must be >= 1")
        if self.max_lag_frames < 1 or self.min_overlap_frames < 3:
            raise SyncError(
                f"max_lag_frames must be >= 1 and min_overlap_frames >= 3, got "
                f"{self.max_lag_frames} and {self.min_overlap_frames}"
            )


# Low-pass filtering (pipeline.filtering.butterworth).


@dataclass(frozen=True)
class FilterConfig:
    """``order``: effective order of the zero-phase filter (even); ``method``: gap filler."""

    cutoff_hz: float = 12.0
    order: int = 4
    max_gap_s: float = 0.2
    method: GapMethod = "pchip"

    def __post_init__(self) -> None:
        if not self.cutoff_hz > 0:
            raise FilteringError(f"cutoff_hz must be positive, got {self.cutoff_hz}")
        if self.order < 2 or self.order % 2:
            raise FilteringError(
                f"order must be even and >= 2 (forwards-backwards doubles it), got {self.order}"
            )
        if not self.max_gap_s >= 0:
            raise FilteringError(f"max_gap_s must be >= 0, got {self.max_gap_s}")
        if self.method not in ("pchip", "cubic"):
            raise FilteringError(f"method must be 'pchip' or 'cubic', got {self.method!r}")


# Left/right swap fixing (pipeline.triangulation.left_right).


@dataclass(frozen=True)
class LeftRightConfig:
    min_gain: float = 2.0
    min_gain_px: float = 1.0
    #: None: one more than the cameras (each pass fixes the surest camera per frame).
    passes: int | None = None


# View agreement in triangulation (pipeline.triangulation.view_agreement).


@dataclass(frozen=True)
class ViewAgreementConfig:
    error_multiple: float = 3.0
    outlier_ratio: float = 1.5
    max_flagged_gap_s: float = 0.2
    fix_left_right: bool = True
    left_right: LeftRightConfig = field(default_factory=LeftRightConfig)


# Marker enhancement (pipeline.enhancement.enhancer).

#: The default enhancer per 2D pose layout, chosen by measurement: the one that wins on real
#: detectors' keypoints and on `markerflow bench enhancers` together, among those whose
#: keypoints (their feature set: pipeline.markers.FEATURE_SETS) the layout detects or derives.
#: markerflow-lstm wins the synthetic benchmark but lost on a real recording's OpenPose
#: keypoints (12.5° from Pose2Sim's joint angles against v0.3's 8.9°; issue 12), so v0.3 stays
#: the default for every layout it covers until ours wins there. (Ours wins bench enhancers'
#: placement condition too, so placement alone does not explain the real-data loss.) COCO-17
#: has no feet: no enhancer covers it, and enhancing it fails with a message.
DEFAULT_ENHANCERS: Final[dict[str, str]] = {
    "body-25": "opencap-v0.3",
    "halpe-26": "opencap-v0.3",
    "coco-wholebody-133": "opencap-v0.3",
    "body-25b": "opencap-v0.3",
    # Small toes derived (pipeline.pose.blazepose_decoding). markerflow-lstm-blazepose, which
    # needs none (body-13-no-small-toe), agrees best across the real sample's camera pairs
    # (7.0 vs 7.7 deg) but loses the synthetic benchmark's blazepose placement to
    # markerflow-lstm on derived toes (5.2 vs 4.4 deg), so it is not the winner of both.
    "blazepose-33": "opencap-v0.3",
}


#: The default for markerflow's 20 keypoints whatever layout they came from (every layout in
#: DEFAULT_ENHANCERS agrees today); runs store the enhancer they used.
DEFAULT_ENHANCER: Final[str] = DEFAULT_ENHANCERS["body-25"]

#: ``enhancer.model`` meaning "DEFAULT_ENHANCERS' choice for the layout the pose step gave",
#: resolved when the enhancement step runs (keypoint uploads only say their layout then).
AUTO_ENHANCER: Final[str] = "auto"


@dataclass(frozen=True)
class EnhancerConfig:
    #: A registered enhancer, or AUTO_ENHANCER (pipeline.enhancement.choice.resolve_enhancer).
    model: str = AUTO_ENHANCER
    #: Keypoint gaps up to this long are interpolated (PCHIP) before enhancement.
    max_gap_s: float = 0.2
    #: Fewer valid frames than this is refused: an LSTM needs context.
    min_valid_frames: int = 10
    #: onnxruntime intra-op threads per session; explicit so worker processes don't oversubscribe.
    intra_op_threads: int = 1


# The still window scaling uses (pipeline.opensim.static_window).


@dataclass(frozen=True)
class StaticWindowConfig:
    """Defaults follow OpenCap: 1 s window, 3 mm start, +1 mm steps, 15 mm at most."""

    window_s: float = 1.0
    min_window_s: float = 0.5
    window_step_s: float = 0.1
    start_threshold_mm: float = 3.0
    threshold_step_mm: float = 1.0
    max_threshold_mm: float = 15.0
    min_marker_fraction: float = 0.8
    #: A trial shorter than ``min_window_s`` (a 0.2 s static trial) is searched with windows
    #: of its own length down to this many frames.
    min_frames: int = 5
    #: Low-pass applied before measuring motion; ``None`` measures the raw trajectories.
    smoothing_cutoff_hz: float | None = 1.0

    def __post_init__(self) -> None:
        # The search loops shorten the window and raise the threshold by these steps.
        if not 0 < self.min_window_s <= self.window_s:
            raise StaticTrialError(
                f"static_window: min_window_s {self.min_window_s:g} must be > 0 and at most "
                f"window_s {self.window_s:g}"
            )
        if not (self.window_step_s > 0 and self.threshold_step_mm > 0):
            raise StaticTrialError(
                "static_window: window_step_s and threshold_step_mm must be > 0, got "
                f"{self.window_step_s:g} and {self.threshold_step_mm:g}"
            )
        if not 0 < self.start_threshold_mm <= self.max_threshold_mm:
            raise StaticTrialError(
                f"static_window: start_threshold_mm {self.start_threshold_mm:g} must be > 0 and "
                f"at most max_threshold_mm {self.max_threshold_mm:g}"
            )


# OpenSim scaling and IK (pipeline.opensim.scaling, pipeline.opensim.ik).


@dataclass(frozen=True)
class ScalingConfig:
    """Plausibility bounds for the scale factors, and the still-window search."""

    min_factor: float = 0.5
    max_factor: float = 1.6
    max_left_right_mismatch: float = 0.20
    max_height_mismatch: float = 0.20
    static_window: StaticWindowConfig = field(default_factory=StaticWindowConfig)
    match_static_pose: bool = True
    static_pose_ik: bool = True
    opensim_log_level: str = "info"

    def __post_init__(self) -> None:
        if not 0 < self.min_factor < self.max_factor:
            raise ScalingError(
                f"min_factor {self.min_factor:g} must be > 0 and below max_factor "
                f"{self.max_factor:g}; every scale factor outside them is refused"
            )


#: Both Pose2Sim IK setups hold L5_S1_Flex_Ext at 0 with weight 0.1. OpenSim divides the marker
#: weights by their sum but not coordinate-task weights, so that prior outweighs every marker
#: ~100x and locks lumbar flexion: 10 deg of true flexion came out as 0.1 deg, 6 mm off the
#: markers. The torso markers determine it well, so the task is off by default.
TASK_WEIGHTS = (("L5_S1_Flex_Ext", 0.0),)
#: The setups' own weights are 1-20; far above, one task drowns every other.
MAX_TASK_WEIGHT = 1e6


@dataclass(frozen=True)
class IKConfig:
    """``accuracy`` 1e-8 converges (the setups' 1e-5 left the demo's arm_rot_r 11.7 deg off, by the
    frame IK began at; 1e-7 still left the arms' flat directions 0.03-0.07 deg off, enough
    to make a chunked solve differ from a serial one, for 4% less time). ``task_weights``
    overrides the setup's by marker or coordinate name (0: off); frames seeing under
    ``min_markers_per_frame`` IK markers are skipped. ``trim_model``/``unclamp``: see
    opensim_setup.trim_for_ik."""

    accuracy: float = 1e-8
    trim_model: bool = True
    unclamp: bool = True
    task_weights: tuple[tuple[str, float], ...] = TASK_WEIGHTS
    min_markers_per_frame: int = 1
    opensim_log_level: str = "info"

    def __post_init__(self) -> None:
        bad = [(n, w) for n, w in self.task_weights if not 0 <= w <= MAX_TASK_WEIGHT]
        if bad:
            name, weight = bad[0]
            raise InverseKinematicsError(
                f"task_weights: {name}'s weight {weight:g} must be >= 0 and <= "
                f"{MAX_TASK_WEIGHT:g} (0 turns the task off)"
            )


@dataclass(frozen=True)
class UncertaintyConfig:
    """The uncertainty step (pipeline.uncertainty): ``mode`` "auto" runs it, "off" skips it.
    Each trial is re-solved with each camera left out (3 or more cameras) and ``samples``
    times with its 2D keypoints resampled from the run's own reprojection residuals, all
    through triangulation, filtering, enhancement and IK; IK only on a subset of frames, so
    that the re-solves together solve ``ik_budget`` times the trial's own IK frames. A DOF
    whose stated 1-sigma exceeds ``poorly_observed_deg`` is named poorly observed. ``seed``: the
    resampling's, so a run is reproducible."""

    mode: Literal["auto", "off"] = "auto"
    samples: int = 4
    ik_budget: float = 0.6
    poorly_observed_deg: float = 5.0
    seed: int = 0


@dataclass(frozen=True)
class CalibrationConfig:
    """Calibration refinement from the subject (pipeline.calibration.refine): ``refine`` "on"
    bundle-adjusts the cameras' extrinsics on the trial's 2D keypoints before triangulating,
    "auto" does so when a camera's pairs reproject ``trigger_ratio`` times worse than the
    pairs without it (3 cameras or more), "off" never. ``move``: which cameras may move,
    "outliers" (those; the others hold the world frame; none: all) or "all" (the best camera
    and its baseline to the next hold it). On frames spread over the trial, at most
    ``max_views`` views (camera x keypoint), with a soft-L1 loss of ``loss_px`` (at
    1920x1080; scaled to the image); a camera ``prior_mm`` or ``prior_deg`` from its
    calibration costs as much as one view ``loss_px`` off.
    Off by default, by measurement: on the real Pose2Sim sample "auto" brings cam03's pairs
    from 8.5 to 4.9 px, yet the camera pairs end no nearer the whole rig's result (7.76 vs
    7.72 deg mean, disjoint pairs unchanged), and "all" moves every camera 7-9 cm and leaves
    disjoint pairs further apart (13.9 vs 11.0 deg)."""

    refine: Literal["auto", "on", "off"] = "off"
    trigger_ratio: float = 1.5
    move: Literal["outliers", "all"] = "outliers"
    max_views: int = 5000
    loss_px: float = 3.0
    prior_mm: float = 20.0
    prior_deg: float = 1.0


# Dynamics (pipeline.dynamics).

WELDED_JOINTS: Final = (
    "subtalar_r",
    "subtalar_l",
    "mtp_r",
    "mtp_l",
    "radioulnar_r",
    "radioulnar_l",
    "radius_hand_r",
    "radius_hand_l",
    "head_torso",
    "acromial_r",
    "acromial_l",
    "elbow_r",
    "elbow_l",
)

DynamicsMode = Literal["off", "torque", "muscle"]
#: A window bound in seconds, or "auto": the IK's own start/end (capped by ``max_window_s``).
WindowBound = float | Literal["auto"]


@dataclass(frozen=True)
class DynamicsConfig:
    """The dynamics step (pipeline.dynamics, docs/dynamics.md): ``mode`` "off" skips it (the
    run is as it was without dynamics); "torque" drives every joint with a coordinate
    actuator (``reserve_optimal_force_nm`` per unit control) and lets only foot-ground contact
    hold the body up, unless ``residual_optimal_force`` > 0 adds pelvis residuals; "muscle"
    is refused (not built yet). The tracked window is ``window_start_s``..``window_end_s``
    (or "auto"), solved on ``mesh_intervals`` Hermite-Simpson intervals, with ``padding_s``
    more on each side where the kinematics allow (solved, not reported).
    ``tracking_weight`` weighs the coordinate (value and speed) tracking, ``effort_weight``
    the squared actuator controls. ``floor_height_m``: the floor's height in the model's
    ground frame, or "auto" (where the tracked kinematics get body weight on average);
    ``belt_speed_m_s``, for treadmill trials, the belt's speed along +x in the direction of
    walking. The contact follows opencap-processing (6 spheres per foot of 32 mm, 1e6 N/m,
    2 s/m, friction 0.8/0.8/0.5, 0.2 m/s); the filter and weights were set on bench dynamics
    (docs/dynamics.md has the sweep)."""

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
    #: Moco's implicit multibody dynamics instead of explicit forward dynamics: off, as on the
    #: tests' reduced problem it ran 1000 iterations unconverged where explicit took 85.
    implicit_dynamics: bool = False
    #: CasADi threads for the model's function evaluations (1: none in parallel).
    solver_threads: int = 1
    #: Joints welded for the solve at their mean pose over the window (those the model has;
    #: their coordinates are not tracked): the feet's subtalar and toe joints, as in the
    #: walking example the settings were set on, and the arms and head. With the arms free,
    #: the Pose2Sim model's solve did not converge (a synthetic stance: restoration after 40
    #: iterations; welded: 12 iterations, 5 s, vertical GRF 99.9 %BW).
    welded_joints: tuple[str, ...] = WELDED_JOINTS

    def __post_init__(self) -> None:
        # Bounds of single fields are pipeline.config_limits.LIMITS'; these span fields or modes.
        if self.mode == "muscle":
            raise DynamicsError("mode 'muscle' is not built yet; use 'torque'")
        start, end = self.window_start_s, self.window_end_s
        if start != "auto" and end != "auto" and float(end) <= float(start):
            raise DynamicsError(
                f"the window ends (window_end_s {end}) before it starts (window_start_s "
                f"{start}); swap them"
            )
