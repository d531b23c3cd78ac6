"""The frames of moving trials that a model can be scaled on when there is no static trial.

As Pose2Sim scales on a whole dynamic trial (``kinematics.perform_scaling`` and
``best_coords_for_measurements``: it drops the fastest frames and those with large hip or knee
angles, ``large_hip_knee_angles`` = 45, then scales on trimmed means of the marker-pair
distances), rather than on one short window, whose few frames may catch the bottom of a
squat. Frames qualify in levels, the first level with at least ``min_frames`` frames over all
trials winning:

1. ``standing``: knees and hips nearly straight, trunk near vertical, both feet near the
   trial's floor, and not among the fastest frames;
2. ``straight legs``: knees and hips nearly straight, not among the fastest (a trial lying
   down, a walk with no double support);
3. ``least flexed``: the frames with the least flexed knees and hips, however flexed.

Of those, the frames whose marker-pair distances are most atypical are trimmed (a
per-frame stand-in for Pose2Sim's trimmed means: OpenSim's ScaleTool averages each pair's
distance over every frame it is given). Each kept frame is then moved rigidly (Kabsch on the
torso) onto the most upright one: distances, all that measurement-based scaling reads, do not
change, and the frames' mean, which scaling poses the generic model in, is a plausible
standing pose rather than a blur of a walk across the room.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.trajectories import MarkerTrajectories

#: Torso markers the frames are aligned on (those present): keypoints, then pelvis markers.
TORSO = (
    "Neck", "RShoulder", "LShoulder", "midHip", "RHip", "LHip",
    "r.ASIS_study", "L.ASIS_study", "r.PSIS_study", "L.PSIS_study", "C7_study",
)  # fmt: skip
LEVELS = ("standing", "straight legs", "least flexed")


@dataclass(frozen=True)
class FrameCriteria:
    """When a frame's pose suits scaling (angles in degrees, heights in metres).

    Hips and knees flexed up to 45 deg (Pose2Sim's ``large_hip_knee_angles``): at 30 deg the
    real sample (knees never straighter than 27 deg) had only its least flexed frames left,
    and their mean pose flipped its left foot in IK (subtalar -93 deg, vs -44 at 45 deg).
    """

    max_knee_flexion_deg: float = 45.0
    max_hip_flexion_deg: float = 45.0
    max_trunk_tilt_deg: float = 30.0
    #: Both ankles at most this far above the trial's floor (its 5th-percentile ankle height).
    max_foot_height_m: float = 0.08
    fastest_fraction: float = 0.1
    #: Fraction of the qualifying frames trimmed for atypical marker-pair distances.
    trim_fraction: float = 0.4
    min_frames: int = 10
    #: At most this many frames (evenly spaced) go to the ScaleTool: enough for the means.
    max_frames: int = 1000
    #: A marker seen in at least this fraction of a trial's frames must be seen in each
    #: frame used (one NaN spoils a scaling pair); rarer ones are left to be dropped.
    min_marker_fraction: float = 0.8


@dataclass(frozen=True)
class FrameChoice:
    """Frames of trial ``trial`` (indices into it) that qualified at ``level``."""

    trial: str
    level: str
    indices: np.ndarray
    flexion_deg: np.ndarray  # (len(indices),) worst knee or hip flexion, to pick a reference


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(T,)`` angle between ``(T, 3)`` vectors; NaN where either is missing."""
    cos = np.sum(a * b, axis=1) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def pose_measures(traj: MarkerTrajectories) -> dict[str, np.ndarray] | None:
    """Per frame ``(T,)``: worst knee and hip flexion, trunk tilt from +Y (deg), higher
    ankle above the floor (m), and marker speed (m/s); None without the leg keypoints."""
    need = ("Neck", "RHip", "LHip", "RKnee", "LKnee", "RAnkle", "LAnkle")
    if not all(n in traj.names for n in need):
        return None
    m = {n: traj.marker(n) for n in need}
    down = (m["RHip"] + m["LHip"]) / 2 - m["Neck"]
    thighs = {side: m[f"{side}Knee"] - m[f"{side}Hip"] for side in "RL"}
    # np.max, not fmax: a frame missing either leg stays NaN (unjudged)
    knee = np.max([_angle_deg(t, m[f"{s}Ankle"] - m[f"{s}Knee"]) for s, t in thighs.items()], 0)
    hip = np.max([_angle_deg(t, down) for t in thighs.values()], axis=0)
    tilt = _angle_deg(-down, np.tile([0.0, 1.0, 0.0], (traj.n_frames, 1)))
    ankles = np.stack([m["RAnkle"][:, 1], m["LAnkle"][:, 1]], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN frames stay NaN
        floor = np.nanpercentile(np.nanmin(ankles, axis=1), 5)
        steps = np.linalg.norm(np.diff(traj.positions, axis=0), axis=2)
        speed = np.nanmedian(steps, axis=1) * traj.rate_hz
    speed = np.concatenate([speed[:1], speed]) if speed.size else np.zeros(traj.n_frames)
    return {
        "knee": knee,
        "hip": hip,
        "tilt": tilt,
        "foot": np.max(ankles, axis=1) - floor,
        "speed": speed,
    }


def complete_frames(traj: MarkerTrajectories, min_fraction: float) -> np.ndarray:
    """``(T,)`` bool: frames that see every marker seen in ``min_fraction`` of the frames."""
    seen = np.isfinite(traj.positions).all(axis=2)  # (T, M)
    common = seen.mean(axis=0) >= min_fraction
    if not common.any():
        return np.zeros(traj.n_frames, dtype=bool)
    return seen[:, common].all(axis=1)


def qualifying(
    trial: str, traj: MarkerTrajectories, criteria: FrameCriteria
) -> dict[str, FrameChoice]:
    """The frames of ``traj`` that qualify at each level (see the module docstring)."""
    ok = complete_frames(traj, criteria.min_marker_fraction)
    meas = pose_measures(traj)
    if meas is None:  # no leg keypoints to judge the pose by: every complete frame
        idx = np.flatnonzero(ok)
        return {LEVELS[-1]: FrameChoice(trial, LEVELS[-1], idx, np.zeros(idx.size))}
    flex = np.maximum(meas["knee"], meas["hip"])  # NaN where either is unjudged
    ok &= np.isfinite(flex)
    speed = np.where(ok, meas["speed"], np.nan)
    slow = ok.copy()
    if np.isfinite(speed).sum() >= 2 * criteria.min_frames:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            cut = np.nanpercentile(speed, 100 * (1 - criteria.fastest_fraction))
        slow &= ~(speed > cut)
    straight = (
        slow
        & (meas["knee"] <= criteria.max_knee_flexion_deg)
        & (meas["hip"] <= criteria.max_hip_flexion_deg)
    )
    standing = (
        straight
        & (meas["tilt"] <= criteria.max_trunk_tilt_deg)
        & (meas["foot"] <= criteria.max_foot_height_m)
    )
    valid = np.flatnonzero(ok)
    n_least = min(valid.size, max(criteria.min_frames, valid.size // 5))
    least = valid[np.argsort(flex[valid], kind="stable")[:n_least]]
    out = {}
    for level, idx in zip(
        LEVELS, (np.flatnonzero(standing), np.flatnonzero(straight), np.sort(least)), strict=True
    ):
        out[level] = FrameChoice(trial, level, idx, flex[idx])
    return out


def choose_level(per_trial: Sequence[dict[str, FrameChoice]], min_frames: int) -> list[FrameChoice]:
    """The first level at which the trials together have ``min_frames`` frames (else the
    last level), as one choice per trial that has frames at it."""
    for level in LEVELS:
        chosen = [q[level] for q in per_trial if level in q and q[level].indices.size]
        if sum(c.indices.size for c in chosen) >= min_frames or level == LEVELS[-1]:
            return chosen
    return []  # unreachable: the last level always returns


def pair_distances(traj: MarkerTrajectories, pairs: Sequence[tuple[str, str]]) -> np.ndarray:
    """``(T, P)`` distances of the marker ``pairs`` present in ``traj`` (NaN where unseen)."""
    ix = {n: i for i, n in enumerate(traj.names)}
    cols = [
        np.linalg.norm(traj.positions[:, ix[a]] - traj.positions[:, ix[b]], axis=1)
        for a, b in pairs
        if a in ix and b in ix
    ]
    return np.stack(cols, axis=1) if cols else np.zeros((traj.n_frames, 0))


def typical_frames(distances: np.ndarray, trim_fraction: float, min_frames: int) -> np.ndarray:
    """Indices (sorted) of the rows of ``distances`` ``(N, P)`` to keep: the ``1 -
    trim_fraction`` (at least ``min_frames``) whose pair distances are nearest their
    medians, by the mean relative deviation over the pairs each frame sees."""
    n = distances.shape[0]
    keep = min(n, max(min_frames, int(np.ceil((1 - trim_fraction) * n))))
    if distances.shape[1] == 0 or keep == n:
        return np.arange(n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a pair never seen
        rel = np.abs(distances / np.nanmedian(distances, axis=0) - 1)
        score = np.nanmean(rel, axis=1)
    score = np.where(np.isfinite(score), score, np.inf)
    return np.sort(np.argsort(score, kind="stable")[:keep])


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R`` (3, 3) and translation ``t`` (3,) with ``src @ R.T + t`` closest to
    ``dst`` (both ``(K, 3)``, K >= 3, not collinear), without reflection."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return rot, cd - cs @ rot.T


def aligned_frames(
    frames: Sequence[np.ndarray], names: tuple[str, ...], reference: np.ndarray
) -> np.ndarray:
    """``frames`` (each ``(M, 3)``) moved rigidly so that their torso markers best match
    ``reference`` ``(M, 3)``; frames with fewer than 3 torso markers stay where they are."""
    torso = [i for i, n in enumerate(names) if n in TORSO]
    out = []
    for pos in frames:
        both = [i for i in torso if np.isfinite(pos[i]).all() and np.isfinite(reference[i]).all()]
        if len(both) < 3:
            out.append(pos)
            continue
        rot, t = kabsch(pos[both], reference[both])
        out.append(pos @ rot.T + t)
    return np.stack(out)
