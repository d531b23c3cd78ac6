"""2D pose estimation: keypoint layouts, the estimator protocol, subject selection, readers.

The ONNX top-down estimator is :class:`pipeline.pose.topdown.TopDownPoseEstimator`; readers
of keypoints made elsewhere are in :mod:`pipeline.pose.keypoint_files`. (Imported from
their modules, not here, so that ``pipeline.pose.cards`` can use this package's layouts.)
"""

from pipeline.pose.layouts import LAYOUTS, Layout, get_layout, require_feet, to_markerflow
from pipeline.pose.result import PoseEstimator, PoseResult
from pipeline.pose.tracking import TrackingConfig, select_subject

__all__ = [
    "LAYOUTS",
    "Layout",
    "PoseEstimator",
    "PoseResult",
    "TrackingConfig",
    "get_layout",
    "require_feet",
    "select_subject",
    "to_markerflow",
]
