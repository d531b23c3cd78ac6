"""The 2D layout a trial's pose step will give, known before it runs: the pose model's for
videos, the files' own for 2D keypoints. The service resolves enhancer ``auto`` with it when a
run is submitted (so the run records the enhancer from the start), by the one rule
(`pipeline.enhancement.choice.resolve_enhancer`) that the enhancement step applies to the
layout the pose step gave; the two agree because they read the same thing.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from pipeline.pose.keypoint_files import inspect_keypoints_npz
from pipeline.pose.keypoint_zip import inspect_openpose_zip
from pipeline.pose.layouts import BODY_25


def source_layout(path: Path) -> str | None:
    """A keypoint file's layout, read as the pose step reads it (a ``.zip``: a zipped OpenPose
    JSON folder; else an NPZ); None for a JSON folder, whose layout the step infers from all
    its frames."""
    if path.is_dir():
        return None
    if path.suffix.lower() == ".zip":
        return inspect_openpose_zip(path)[1].name
    return inspect_keypoints_npz(path).layout.name


def expected_layout(
    source_kind: Literal["videos", "keypoints"], sources: Sequence[Path], pose_model: str
) -> str | None:
    """The layout of the trial's 2D keypoints: for videos the pose model's (``stub`` gives
    BODY_25), for keypoint files theirs when they all agree; None when unknown or mixed (the
    enhancement step then falls back alike)."""
    if source_kind == "videos":
        if pose_model == "stub":
            return BODY_25.name
        from pipeline.pose.cards import get_pose_model  # reads the registry

        return get_pose_model(None if pose_model == "auto" else pose_model).layout
    layouts = {source_layout(p) for p in sources}
    return layouts.pop() if len(layouts) == 1 else None
