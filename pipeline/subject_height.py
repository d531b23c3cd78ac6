"""The subject's height from triangulated keypoints, for sessions that do not give it.

As Pose2Sim's ``compute_height`` does, sum the body's segments from the floor up (heel to
ankle, ankle to knee, knee to hip, hip to shoulder), side by side, using the frames where
the hips and knees are not deeply bent (crouched frames triangulate worst). Pose2Sim then
adds the shoulder-to-head-top distance; markerflow's 20 keypoints have no head, so the
floor-to-shoulder chain is divided by the shoulder's share of stature instead: acromion
height is 0.818 of stature (Winter, *Biomechanics and Motor Control of Human Movement*,
2009, fig. 4.1). Segments are rigid, so each segment's median length over the kept frames
is robust to a few bad frames and needs no standing still.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import HeightEstimateError
from pipeline.io.atomic import write_json_atomic
from pipeline.subject_limits import HEIGHT_RANGE_M
from pipeline.trajectories import MarkerTrajectories

#: Winter (2009): shoulder (acromion) height / stature.
SHOULDER_HEIGHT_FRACTION = 0.818
#: Pose2Sim's ``large_hip_knee_angles``: frames whose mean hip and knee flexion is above this
#: are left out, unless fewer than ``MIN_FRAMES`` remain.
MAX_FLEXION_DEG = 90.0
MIN_FRAMES = 10

_CHAIN = (("Heel", "Ankle"), ("Ankle", "Knee"), ("Knee", "Hip"), ("Hip", "Shoulder"))


@dataclass(frozen=True)
class HeightEstimate:
    height_m: float
    #: Median length of each floor-to-shoulder segment, both sides averaged (m).
    segments_m: dict[str, float]
    frames_used: int
    method: str = "segment-chain-winter-1"


def _flexion_deg(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``(T,)`` bend at ``b`` between segments b->a and b->c: 0 when a, b, c are in line."""
    u, v = a - b, c - b
    cos = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return 180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def estimate_height(keypoints: MarkerTrajectories, source: str = "keypoints") -> HeightEstimate:
    """Stature (m) from the 20 keypoints ``(T, 20, 3)`` in metres (names: ``KEYPOINTS``)."""
    idx = {n: i for i, n in enumerate(keypoints.names)}
    missing = [
        f"{side}{part}" for side in "RL" for pair in _CHAIN for part in pair
        if f"{side}{part}" not in idx
    ]  # fmt: skip
    if missing:
        raise HeightEstimateError(f"{source}: no {', '.join(sorted(set(missing)))} keypoints")
    pos = keypoints.positions

    def p(name: str) -> np.ndarray:
        return pos[:, idx[name]]

    with np.errstate(invalid="ignore", divide="ignore"):
        knees = [_flexion_deg(p(f"{s}Ankle"), p(f"{s}Knee"), p(f"{s}Hip")) for s in "RL"]
        hips = [_flexion_deg(p(f"{s}Knee"), p(f"{s}Hip"), p(f"{s}Shoulder")) for s in "RL"]
        flexion = np.stack(knees + hips)  # (4, T), NaN where a keypoint is missing
    counted = np.isfinite(flexion).sum(axis=0)
    seen = counted > 0
    mean_flexion = np.where(seen, np.nansum(flexion, axis=0) / np.maximum(counted, 1), np.nan)
    keep = seen & (mean_flexion < MAX_FLEXION_DEG)
    if keep.sum() < MIN_FRAMES:  # a crouching trial: its least-bent frames, as Pose2Sim does
        order = np.argsort(np.where(seen, mean_flexion, np.inf))
        keep = np.zeros_like(seen)
        keep[order[: min(MIN_FRAMES, int(seen.sum()))]] = True
    if keep.sum() < 3:
        raise HeightEstimateError(
            f"{source}: only {int(keep.sum())} frames show the legs and trunk; give "
            "subject.height_m in session.json"
        )
    segments = {}
    for a, b in _CHAIN:
        lengths = [np.linalg.norm(p(f"{s}{b}") - p(f"{s}{a}"), axis=-1)[keep] for s in "RL"]
        medians = [np.nanmedian(x) for x in lengths if np.isfinite(x).sum() >= 3]
        if not medians:
            raise HeightEstimateError(
                f"{source}: the {a.lower()}-to-{b.lower()} segment is seen in fewer than 3 "
                "frames; give subject.height_m in session.json"
            )
        segments[f"{a.lower()}_{b.lower()}"] = float(np.mean(medians))
    height = sum(segments.values()) / SHOULDER_HEIGHT_FRACTION
    return HeightEstimate(float(height), segments, int(keep.sum()))


def session_height(
    given_m: float | None, keypoints: MarkerTrajectories, cache: Path, trial: str
) -> tuple[float, dict[str, Any]]:
    """``(height, how)``: the session's height, else one estimated once per output.

    The first trial to need it (the static one, processed first) estimates it from its
    keypoints and writes ``cache``; later trials and scaling reuse that, so the enhancer and
    the scaled model see one height.
    """
    if given_m is not None:
        return given_m, {"height_m": given_m, "source": "session"}
    if cache.is_file():
        how = json.loads(cache.read_text())
        return float(how["height_m"]), how
    est = estimate_height(keypoints, f"trial {trial}")
    lo, hi = HEIGHT_RANGE_M
    if not lo <= est.height_m <= hi:
        raise HeightEstimateError(
            f"trial {trial}: the keypoints give a height of {est.height_m:.2f} m, outside "
            f"{lo}-{hi} m (a calibration in the wrong unit?); give subject.height_m"
        )
    how = {
        "height_m": est.height_m,
        "source": "estimated",
        "trial": trial,
        "frames_used": est.frames_used,
        "segments_m": est.segments_m,
        "method": est.method,
    }
    write_json_atomic(cache, how)
    return est.height_m, how
