"""Typed pipeline errors. Each message says what to fix, not just what broke."""

from __future__ import annotations

from pathlib import Path


class PipelineError(Exception):
    """Base class for every failure the pipeline reports to a user."""


class InputShapeError(PipelineError):
    """An array does not have the shape a stage requires."""


class MissingKeypointsError(PipelineError):
    """Keypoints a stage needs are absent from its input."""


class SubjectError(PipelineError):
    """Subject anthropometrics (height, mass) are missing or implausible."""


class InsufficientDataError(PipelineError):
    """Too few valid frames to run a stage."""


class TrcFormatError(PipelineError):
    """A .trc file cannot be parsed."""


class MotFormatError(PipelineError):
    """A .mot/.sto file cannot be parsed."""


class ModelAssetError(PipelineError):
    """A registry model or its files are missing or corrupt."""


class FeatureSetError(ModelAssetError):
    """An enhancer names an unknown feature set, or its files disagree with the one it names."""


class ScalingError(PipelineError):
    """OpenSim scaling failed or produced implausible scale factors."""


class InverseKinematicsError(PipelineError):
    """OpenSim inverse kinematics failed."""


class DynamicsError(PipelineError):
    """The dynamics step (contact model, Moco tracking solve, loads, inverse dynamics) failed."""


class StaticTrialError(PipelineError):
    """No still window suitable for scaling was found in a static trial."""


class MotionLibraryError(PipelineError):
    """An unknown motion was requested from the synthetic motion library."""


class CalibrationError(PipelineError):
    """A camera calibration is missing, malformed, or could not be computed from the images."""


class SyncError(PipelineError):
    """The cameras' videos could not be aligned in time."""


class TriangulationError(PipelineError):
    """2D keypoints could not be turned into 3D points (e.g. cameras and views disagree)."""


class FilteringError(PipelineError):
    """Trajectories could not be gap-filled or low-pass filtered as configured."""


class PoseError(PipelineError):
    """Base class for every failure of the 2D pose stage."""


class UnknownLayoutError(PoseError):
    """A keypoint layout name or keypoint count is not one markerflow knows."""


class NoFootKeypointsError(PoseError):
    """The layout has no heel/toe keypoints, which the enhancer's body model needs."""


class PoseModelError(PoseError, ModelAssetError):
    """A pose or person-detector model is missing, corrupt, or disagrees with its card."""


class KeypointFileError(PoseError):
    """A keypoint file (OpenPose JSON, NPZ) cannot be read."""


class FrameError(PoseError):
    """A video frame is not an (H, W, 3) uint8 BGR image."""


class SessionFormatError(PipelineError):
    """A session document (session.json) does not follow the markerflow-session schema."""


class HeightEstimateError(PipelineError):
    """The keypoints cannot give the subject's height; the session must state it."""


class MarkerSetError(PipelineError):
    """An unknown marker set was requested."""


class MocapError(PipelineError):
    """A motion-capture file cannot be read or converted."""


class VideoError(PipelineError):
    """A video cannot be opened, decoded, or does not match its camera's calibration."""


class SessionError(PipelineError):
    """session.json is invalid; ``problems`` lists every one found."""

    def __init__(self, path: Path, problems: list[str]) -> None:
        self.problems = problems
        listing = "; ".join(problems)
        super().__init__(f"{path}: {len(problems)} problem(s): {listing}")


class ConfigError(PipelineError):
    """A run config has an unknown key, a value of the wrong type, or one out of its limits."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(f"{path}: {message}" if path else message)
