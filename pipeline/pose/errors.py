"""Typed errors of the 2D pose stage. Each message says what to do about it."""

from __future__ import annotations

from pipeline.errors import ModelAssetError, PipelineError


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
