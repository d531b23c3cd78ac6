"""Typed pipeline errors. Each message says what to fix, not just what broke."""

from __future__ import annotations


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


class ScalingError(PipelineError):
    """OpenSim scaling failed or produced implausible scale factors."""


class InverseKinematicsError(PipelineError):
    """OpenSim inverse kinematics failed."""


class StaticTrialError(PipelineError):
    """No still window suitable for scaling was found in a static trial."""


class MotionLibraryError(PipelineError):
    """An unknown motion was requested from the synthetic motion library."""
