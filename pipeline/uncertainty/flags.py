"""Trust flags: what a reader of a run should know before believing it.

A trial is flagged when a camera stands out (leaving it out moves the joint angles far more
than leaving out any other, or its views reproject far worse, or most of them were rejected:
miscalibrated, moved, or following another person), or when frames had fewer than two good
views. A DOF whose stated interval is wider than the run config's bound is "poorly observed":
named, not a flag of the trial (hip rotation is poorly observed by video on any rig).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.filtering.gaps import find_runs

#: A camera whose leave-out effect is this many times the median of the others' stands out...
EFFECT_RATIO = 3.0
#: ...when it also moves the joint angles by at least this much (deg RMS)...
EFFECT_MIN_DEG = 3.0
#: ...among at least this many re-solved cameras (with three, leaving one out leaves a pair,
#: whose geometry alone makes the effects differ twofold on clean synthetic trials).
EFFECT_MIN_CAMERAS = 4
#: A camera reprojecting this many times worse than the median of the others stands out...
RESIDUAL_RATIO = 2.0
#: ...when its median residual is at least this (px).
RESIDUAL_MIN_PX = 3.0
#: A camera whose views are used for fewer than this fraction of the points it saw.
MIN_USED_FRACTION = 0.5
#: A view is good when at least this fraction of the keypoints are seen confidently.
GOOD_VIEW_FRACTION = 0.5


def _median_others(values: dict[str, float], name: str) -> float:
    others = [v for k, v in values.items() if k != name and np.isfinite(v)]
    return float(np.median(others)) if others else float("nan")


def camera_flags(
    names: Sequence[str],
    effect_deg: dict[str, float],
    residual_px: dict[str, float],
    used_fraction: dict[str, float],
) -> list[dict[str, Any]]:
    """One flag per camera that stands out, naming why."""
    flags = []
    for name in names:
        why = []
        effect = effect_deg.get(name)
        if effect is not None and len(effect_deg) >= EFFECT_MIN_CAMERAS:
            others = _median_others(effect_deg, name)
            if effect >= EFFECT_MIN_DEG and effect > EFFECT_RATIO * others:
                why.append(
                    f"leaving {name} out moves the joint angles by {effect:.1f} deg RMS, the "
                    f"other cameras by {others:.1f}"
                )
        res = residual_px.get(name, float("nan"))
        others_px = _median_others(residual_px, name)
        if len(residual_px) >= 3 and res >= RESIDUAL_MIN_PX and res > RESIDUAL_RATIO * others_px:
            why.append(f"its views reproject {res:.1f} px (median), the others {others_px:.1f}")
        used = used_fraction.get(name, 1.0)
        if used < MIN_USED_FRACTION:
            why.append(f"only {100 * used:.0f}% of its views agree with the other cameras")
        if why:
            flags.append(
                {
                    "reason": "camera",
                    "camera": name,
                    "message": f"{name} stands out: {'; '.join(why)}. Check its calibration, "
                    "whether it moved, and that it follows the subject (not a bystander); "
                    f"or leave it out with selection.cameras",
                }
            )
    return flags


def few_view_frames(
    views: np.ndarray, min_confidence: float, fps: float
) -> tuple[list[tuple[int, int]], dict[str, Any] | None]:
    """``(C, T, K, 3)`` views -> the stretches ``[start, stop)`` of frames with fewer than two
    good views, and a flag for them (None when there are none)."""
    seen = np.isfinite(views[..., :2]).all(axis=-1) & (views[..., 2] >= min_confidence)
    good = seen.mean(axis=2) >= GOOD_VIEW_FRACTION  # (C, T)
    short = good.sum(axis=0) < 2
    runs = [(int(a), int(b)) for a, b in find_runs(short)]
    if not runs:
        return runs, None
    frames = int(short.sum())
    return runs, {
        "reason": "few_views",
        "message": f"{frames} frame(s) ({frames / fps:.2f} s) in {len(runs)} stretch(es) have "
        "fewer than two good views; their joint angles rest on interpolation. Add a camera "
        "or reduce occlusions",
    }


def dof_note(poor: Sequence[str], bound_deg: float) -> str | None:
    """What to say of the DOFs whose stated 1-sigma exceeds ``bound_deg`` (None: none do)."""
    if not poor:
        return None
    return (
        f"{', '.join(poor)}: stated 1-sigma above {bound_deg:g} deg; treat these angles as "
        "rough (more cameras, or cameras facing the joint, narrow them)"
    )


def trust_summary(result: dict[str, Any]) -> dict[str, Any] | None:
    """What a run says of itself in the API: the flags and each DOF's interval (None when the
    step was off)."""
    if result.get("mode") == "off":
        return None
    return {
        "flagged": bool(result["flagged"]),
        "flags": result["flags"],
        "dofs": {
            dof: {
                "sigma_deg": round(v["sigma_deg"], 3),
                "bound95_deg": round(v["bound95_deg"], 3),
                "poorly_observed": bool(v["poorly_observed"]),
            }
            for dof, v in result["dofs"].items()
        },
        "poorly_observed": list(result.get("poorly_observed", [])),
        "calibration": result["calibration"],
    }
