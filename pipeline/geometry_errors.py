"""Typed errors of the camera-geometry stages: calibration, sync, triangulation, filtering.

Shape problems in their inputs raise :class:`pipeline.errors.InputShapeError`; these classes
cover failures of the data itself and say what to re-record or re-run.
"""

from __future__ import annotations

from pipeline.errors import PipelineError


class CalibrationError(PipelineError):
    """A camera calibration is missing, malformed, or could not be computed from the images."""


class SyncError(PipelineError):
    """The cameras' videos could not be aligned in time."""


class TriangulationError(PipelineError):
    """2D keypoints could not be turned into 3D points (e.g. cameras and views disagree)."""


class FilteringError(PipelineError):
    """Trajectories could not be gap-filled or low-pass filtered as configured."""
