"""Which person is the subject when several people are in view of several cameras.

Candidates, per camera: ``(T, P_c, K, 3)`` keypoints (x, y px, confidence), NaN rows for
absent people; the order of the people may change from frame to frame.

1. Each camera proposes the subject: :func:`pipeline.pose.tracking.select_subject` (the
   largest person first, then continuity), or the caller's ``per_camera_choice``.
2. Every person of camera 0 (the reference) is triangulated with every person of each other
   camera, all frames at once; a pair's error in a frame is the median over keypoints. A
   detection goes to the person of camera 0 it agrees with best (error <= ``consistent_px``);
   a person of camera 0 with such a partner is a 3D person, placed on the floor (x, z) by its
   most consistent pair, and seen in each camera by the most consistent detection that
   meets it there (so someone on the same ray of one camera is not taken for it).
3. 3D people are linked from frame to frame by floor position, each moving at most
   ``max_jump_m`` plus ``max_step_m_per_frame`` per frame since last seen. Per-camera tracks
   are not linked on their own: a tracker that loses the subject behind a bystander follows
   the bystander from then on, in each camera at another time (a known OpenCap failure). The
   subject is the 3D track with the best score: one vote per camera whose proposal starts on
   it (over its first ``vote_frames`` frames), plus the fraction of frames it is seen, less
   its mean distance from the image centres (0 at the centre, 1 in a corner: the cameras are
   aimed at the subject, which decides a bystander larger in one camera only).
4. Where the subject is not verified in a camera (too few consistent views: occluded, or
   seen by camera 0 only), the detection nearest the projection of its skeleton,
   interpolated between the verified frames around, is taken if within ``max_miss_m``,
   unless it belongs to another 3D person or disagrees with the subject's views; otherwise
   -1. A bystander is never taken for the subject on geometry the cameras contradict.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pipeline.camera import Camera
from pipeline.errors import InputShapeError
from pipeline.pose.tracking import TrackingConfig, boxes_from_keypoints, select_subject
from pipeline.triangulation.dlt import triangulate

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SelectionConfig:
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    #: Keypoints below this confidence are not triangulated.
    min_confidence: float = 0.3
    #: Two people sharing fewer confident keypoints are not compared in that frame.
    min_keypoints: int = 4
    #: Median reprojection error up to which two views show the same person.
    consistent_px: float = 15.0
    #: A person's floor position moves at most this far from where it was last seen ...
    max_jump_m: float = 0.3
    #: ... plus this much per frame since then ...
    max_step_m_per_frame: float = 0.05
    #: ... for at most this many frames.
    max_lost_frames: int = 30
    #: Where the subject is verified in too few cameras, a detection within this of its
    #: interpolated skeleton's projection (median over keypoints, metres at its depth) is
    #: taken; before the first or after the last verified frame, plus max_step_m_per_frame
    #: per frame.
    max_miss_m: float = 0.15
    #: A camera votes for the 3D person its proposal follows over its first this many frames.
    vote_frames: int = 10

    def __post_init__(self) -> None:
        if not min(self.consistent_px, self.max_jump_m, self.max_miss_m) > 0:
            raise ValueError("consistent_px, max_jump_m and max_miss_m must be positive")
        if not self.max_step_m_per_frame >= 0:
            raise ValueError(f"max_step_m_per_frame must be >= 0, got {self.max_step_m_per_frame}")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError(f"min_confidence must be in [0, 1], got {self.min_confidence}")
        if min(self.min_keypoints, self.vote_frames) < 1 or self.max_lost_frames < 0:
            raise ValueError("min_keypoints, vote_frames must be >= 1, max_lost_frames >= 0")

    def reach_m(self, gap_frames: np.ndarray | int) -> np.ndarray:
        return self.max_jump_m + self.max_step_m_per_frame * np.minimum(
            gap_frames, self.max_lost_frames
        )


@dataclass(frozen=True, eq=False)
class SubjectSelection:
    """``indices[c]`` ``(T,)`` int: the subject's row in camera c's candidates, -1 none;
    ``reprojection_px`` ``(T,)``: median over keypoints of the triangulation error of the
    selected views (NaN with fewer than 2)."""

    indices: tuple[np.ndarray, ...]
    reprojection_px: np.ndarray


@dataclass(frozen=True, eq=False)
class _People:
    """Per frame and person i of camera 0: ``found`` (T, P0) a consistent partner exists;
    ``views`` (T, P0, C) the person's row per camera (-1 none); ``centre`` (T, P0, 2) its
    floor position x, z m."""

    found: np.ndarray
    views: np.ndarray
    centre: np.ndarray


def _nanmedian(a: np.ndarray, axis: int) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices give NaN
        return np.nanmedian(a, axis=axis)


def _check(
    candidates: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    per_camera_choice: Sequence[np.ndarray] | None,
) -> tuple[list[np.ndarray], list[np.ndarray] | None]:
    if len(candidates) < 2:
        raise InputShapeError(f"choosing across cameras needs 2+ cameras, got {len(candidates)}")
    if len(cameras) != len(candidates):
        raise InputShapeError(f"{len(candidates)} cameras of candidates, {len(cameras)} cameras")
    cands = []
    for cam, cand in zip(cameras, candidates, strict=True):
        arr = np.array(cand, dtype=float)
        if arr.ndim != 4 or arr.shape[3] != 3:
            raise InputShapeError(
                f"{cam.name}: candidates must be (T, P, K, 3) x, y, confidence; got {arr.shape}"
            )
        if cands and arr.shape[::2] != cands[0].shape[::2]:
            raise InputShapeError(
                f"{cam.name}: candidates {arr.shape} differ from {cameras[0].name}'s "
                f"{cands[0].shape} in frames T or keypoints K"
            )
        arr[..., 2] = np.where(np.isfinite(arr[..., :2]).all(-1), np.nan_to_num(arr[..., 2]), 0)
        cands.append(arr)
    if per_camera_choice is None:
        return cands, None
    if len(per_camera_choice) != len(cands):
        raise InputShapeError(f"per_camera_choice has {len(per_camera_choice)} cameras")
    choices = []
    for cam, cand, choice in zip(cameras, cands, per_camera_choice, strict=True):
        ch = np.asarray(choice)
        T, P = cand.shape[:2]
        if ch.shape != (T,) or not np.issubdtype(ch.dtype, np.integer):
            raise InputShapeError(f"{cam.name}: per_camera_choice must be ({T},) ints")
        if np.any((ch < -1) | (ch >= P)):
            raise InputShapeError(f"{cam.name}: per_camera_choice must be in [-1, {P})")
        choices.append(ch.astype(np.int64))
    return cands, choices


def _pairs(
    a: np.ndarray, b: np.ndarray, cams: list[Camera], cfg: SelectionConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Every person of ``a`` with every person of ``b``, all frames at once -> per frame
    median errors ``(T, Pa, Pb)`` px (NaN: not compared) and floor positions ``(T, Pa, Pb, 2)``
    (x, z m; world Y up: people stand side by side, and their height is the noisiest axis)."""
    T, Pa = a.shape[:2]
    Pb = b.shape[1]
    err = np.full((T, Pa, Pb), np.nan)
    centre = np.full((T, Pa, Pb, 2), np.nan)
    for i in range(Pa):
        for j in range(Pb):
            shared = (a[:, i, :, 2] >= cfg.min_confidence) & (b[:, j, :, 2] >= cfg.min_confidence)
            frames = np.flatnonzero(shared.sum(axis=1) >= cfg.min_keypoints)
            if frames.size == 0:
                continue
            pts = np.stack([a[frames, i, :, :2], b[frames, j, :, :2]])
            conf = np.stack([a[frames, i, :, 2], b[frames, j, :, 2]])
            tri = triangulate(pts, conf, cams, cfg.min_confidence, max_reproj_px=None)
            # A shared keypoint that cannot be triangulated (behind a camera) is a mismatch.
            e = np.nan_to_num(tri.reprojection_error_px, nan=np.inf)
            err[frames, i, j] = _nanmedian(np.where(shared[frames], e, np.nan), axis=1)
            centre[frames, i, j] = _nanmedian(tri.points[..., ::2], axis=1)
    return err, centre


def _people(errs: list[np.ndarray], centres: list[np.ndarray], cfg: SelectionConfig) -> _People:
    """The 3D people of every frame (module docstring, 2).

    A detection of camera c goes to the person of camera 0 it agrees with best; a person's
    most consistent pair fixes where it is, and in the other cameras only pairs meeting there
    count: someone on the same ray of one camera is not mistaken for it.
    """
    C, (T, P0) = len(errs) + 1, errs[0].shape[:2]
    t, i = np.arange(T)[:, None], np.arange(P0)
    best = np.full((T, P0), np.inf)
    where = np.full((T, P0, 2), np.nan)
    errs = [_exclusive(err, cfg.consistent_px) for err in errs]
    for err, centre in zip(errs, centres, strict=True):
        if err.shape[2] == 0:
            continue
        e = np.nan_to_num(err, nan=np.inf)
        j = np.argmin(e, axis=2)
        better = e[t, i, j] < best
        best = np.where(better, e[t, i, j], best)
        where = np.where(better[..., None], centre[t, i, j], where)
    views = np.full((T, P0, C), -1)
    views[..., 0] = i
    chosen = np.full((C - 1, T, P0, 2), np.nan)
    for c in range(1, C):
        err, centre = errs[c - 1], centres[c - 1]
        if err.shape[2] == 0:
            continue
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(err) & (
                np.linalg.norm(centre - where[:, :, None], axis=-1) <= cfg.max_jump_m
            )
        closest = np.argmin(np.where(ok, err, np.inf), axis=2)
        views[..., c] = np.where(ok.any(axis=2), closest, -1)
        got = views[..., c] >= 0
        chosen[c - 1][got] = centre[t, i, np.clip(views[..., c], 0, None)][got]
    found = np.isfinite(best)
    return _People(found, views, _nanmedian(chosen, axis=0))


def _exclusive(err: np.ndarray, tol_px: float) -> np.ndarray:
    """``(T, P0, Pc)`` errors, NaN except where consistent and where camera 0's person is the
    one the detection of camera c agrees with best."""
    if err.shape[1] == 0 or err.shape[2] == 0:
        return err
    e = np.nan_to_num(err, nan=np.inf)
    mine = e <= np.min(e, axis=1, keepdims=True)
    return np.where(mine & (e <= tol_px), err, np.nan)


def _link(people: _People, cfg: SelectionConfig) -> np.ndarray:
    """``(T, P0)`` 3D track label of each person found (-1 none), greedy by distance."""
    T, P0 = people.found.shape
    label = np.full((T, P0), -1)
    last_centre: list[np.ndarray] = []
    last_t: list[int] = []
    for t in range(T):
        found = np.flatnonzero(people.found[t])
        if found.size == 0:
            continue
        taken_n: set[int] = set()
        taken_k: set[int] = set()
        if last_t:
            dist = np.linalg.norm(people.centre[t, found][:, None] - np.array(last_centre), axis=2)
            near_n, near_k = np.nonzero(dist <= cfg.reach_m(t - np.array(last_t)))
            for m in np.argsort(dist[near_n, near_k], kind="stable"):
                n, k = int(near_n[m]), int(near_k[m])
                if n not in taken_n and k not in taken_k:
                    taken_n.add(n)
                    taken_k.add(k)
                    label[t, found[n]] = k
        for n in sorted(set(range(found.size)) - taken_n):
            label[t, found[n]] = len(last_t)
            last_centre.append(people.centre[t, found[n]])
            last_t.append(t)
        for n, k in zip(found, label[t, found], strict=True):
            last_centre[k], last_t[k] = people.centre[t, n], t
    return label


def _centrality(cand: np.ndarray, cam: Camera, tracking: TrackingConfig) -> np.ndarray:
    """``(T, P)`` distance of each person's box centre from the image centre / half-diagonal."""
    T, P, K = cand.shape[:3]
    boxes = boxes_from_keypoints(cand.reshape(T * P, K, 3), tracking.min_keypoint_confidence)
    half = np.asarray(cam.image_size, float) / 2
    dist = np.linalg.norm((boxes[:, :2] + boxes[:, 2:]) / 2 - half, axis=1) / np.linalg.norm(half)
    return dist.reshape(T, P)


def _subject(
    people: _People,
    label: np.ndarray,
    proposal: np.ndarray,
    central: list[np.ndarray],
    cfg: SelectionConfig,
) -> np.ndarray | None:
    """``(C, T)`` views of the subject's 3D track (module docstring, 3), or None."""
    C, T = proposal.shape
    n = int(label.max(initial=-1)) + 1
    votes = np.zeros(n)
    for c in range(C):  # the 3D track camera c's proposal starts on
        hit = (people.views[..., c] == proposal[c][:, None]) & (label >= 0)
        hit &= (proposal[c] >= 0)[:, None]
        t, i = np.nonzero(hit)
        if t.size:
            votes[np.bincount(label[t, i][: cfg.vote_frames]).argmax()] += 1
    best, best_score = None, -np.inf
    for k in range(n):
        t, i = np.nonzero(label == k)
        views = people.views[t, i]  # (n_k, C)
        seen = views >= 0
        off = np.concatenate([central[c][t[seen[:, c]], views[seen[:, c], c]] for c in range(C)])
        offset = float(np.nanmean(off)) if np.isfinite(off).any() else 1.0
        score = votes[k] + t.size / T - offset
        if score > best_score:
            best, best_score = (t, views), score
    if best is None:
        return None
    idx = np.full((C, T), -1)
    idx[:, best[0]] = best[1].T
    return idx


def _fill(
    idx: np.ndarray,
    cands: list[np.ndarray],
    cameras: Sequence[Camera],
    people: _People,
    errs: list[np.ndarray],
    cfg: SelectionConfig,
) -> None:
    """Module docstring, 4: fill ``idx`` ``(C, T)`` in place where the subject is unverified."""
    C, T = idx.shape
    verified = idx[0] >= 0
    frames = np.arange(T)
    prev = np.maximum.accumulate(np.where(verified, frames, -1))
    nxt = np.minimum.accumulate(np.where(verified, frames, T)[::-1])[::-1]
    # Between two verified frames the skeleton is interpolated; past the last, it is held.
    held = np.where(prev < 0, nxt - frames, np.where(nxt >= T, frames - prev, 0))
    reach = cfg.max_miss_m + cfg.max_step_m_per_frame * np.minimum(held, cfg.max_lost_frames)
    kp = np.stack([_pick(cand, i) for cand, i in zip(cands, idx, strict=True)])
    points = triangulate(kp[..., :2], kp[..., 2], cameras, cfg.min_confidence, None).points
    before, after = np.where(prev >= 0, prev, nxt), np.where(nxt < T, nxt, prev)
    w = np.where(after > before, (frames - before) / np.maximum(after - before, 1), 0.0)
    a, b = points[before], points[after]
    skeleton = (1 - w[:, None, None]) * a + w[:, None, None] * b
    skeleton = np.where(np.isnan(skeleton), np.where(np.isnan(a), b, a), skeleton)
    centre = _nanmedian(skeleton, axis=1)  # (T, 3)
    subject_i = np.where(verified, idx[0], -1)
    others = people.found & (np.arange(people.found.shape[1]) != subject_i[:, None])
    for c, (cam, cand) in enumerate(zip(cameras, cands, strict=True)):
        P, K = cand.shape[1:3]
        if P == 0:
            continue
        busy = np.zeros((T, P), bool)  # part of another 3D person, or disagrees with the subject
        for i in range(others.shape[1]):
            j = people.views[:, i, c]
            hit = others[:, i] & (j >= 0)
            busy[frames[hit], j[hit]] = True
        if c > 0:
            e = errs[c - 1][frames, np.clip(subject_i, 0, None)]  # (T, P)
            with np.errstate(invalid="ignore"):
                busy |= verified[:, None] & (e > cfg.consistent_px)
        proj = cam.project(skeleton.reshape(-1, 3)).reshape(T, 1, K, 2)
        ok = (cand[..., 2] >= cfg.min_confidence) & np.isfinite(proj).all(axis=-1)
        dist = np.where(ok, np.linalg.norm(cand[..., :2] - proj, axis=-1), np.nan)
        miss_px = np.where(ok.sum(axis=2) >= cfg.min_keypoints, _nanmedian(dist, axis=2), np.inf)
        depth = centre @ cam.R[2] + cam.t[2]
        with np.errstate(invalid="ignore"):
            miss_m = np.where((depth > 0)[:, None], miss_px * depth[:, None] / cam.K[0, 0], np.inf)
            fits = ~busy & (np.nan_to_num(miss_m, nan=np.inf) <= reach[:, None])
        take = (idx[c] < 0) & fits.any(axis=1)
        idx[c, take] = np.argmin(np.where(fits, miss_m, np.inf), axis=1)[take]


def select_across_cameras(
    candidates: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    per_camera_choice: Sequence[np.ndarray] | None = None,
    config: SelectionConfig | None = None,
) -> SubjectSelection:
    """Per camera ``(T, P_c, K, 3)`` candidates -> the subject's row per camera and frame.

    ``per_camera_choice[c]`` ``(T,)`` (-1: none) replaces camera c's own proposal (default:
    :func:`~pipeline.pose.tracking.select_subject`). Algorithm: module docstring.
    """
    cfg = config or SelectionConfig()
    cands, choices = _check(candidates, cameras, per_camera_choice)
    if cands[0].shape[0] == 0:
        return SubjectSelection(tuple(np.zeros(0, np.int64) for _ in cands), np.zeros(0))
    if choices is None:
        choices = [select_subject(cand, cfg.tracking) for cand in cands]
    proposal = np.array(choices, dtype=np.int64).reshape(len(cands), -1)
    pairs = [
        _pairs(cands[0], cands[c], [cameras[0], cameras[c]], cfg) for c in range(1, len(cands))
    ]
    errs = [e for e, _ in pairs]
    people = _people(errs, [c for _, c in pairs], cfg)
    central = [
        _centrality(cand, cam, cfg.tracking) for cand, cam in zip(cands, cameras, strict=True)
    ]
    idx = _subject(people, _link(people, cfg), proposal, central, cfg)
    if idx is None:
        log.warning(
            "nobody in %s agrees with another camera (median reprojection error <= %g px); "
            "keeping each camera's own choice: check the calibration and the sync",
            cameras[0].name,
            cfg.consistent_px,
        )
        idx = proposal.copy()
    else:
        _fill(idx, cands, cameras, people, errs, cfg)
    indices = tuple(np.asarray(i, dtype=np.int64) for i in idx)
    kp = np.stack([_pick(cand, index) for cand, index in zip(cands, indices, strict=True)])
    tri = triangulate(kp[..., :2], kp[..., 2], cameras, cfg.min_confidence, max_reproj_px=None)
    return SubjectSelection(indices, _nanmedian(tri.reprojection_error_px, axis=1))


def apply_selection(
    candidates: Sequence[np.ndarray], selection: SubjectSelection
) -> list[np.ndarray]:
    """Per camera ``(T, P_c, K, 3)`` candidates -> the subject's ``(T, K, 3)`` keypoints;
    ``(NaN, NaN, 0)`` where the index is -1."""
    if len(candidates) != len(selection.indices):
        raise InputShapeError(
            f"{len(candidates)} cameras of candidates, {len(selection.indices)} in the selection"
        )
    out = []
    for cand, index in zip(candidates, selection.indices, strict=True):
        arr = np.asarray(cand, dtype=float)
        if arr.ndim != 4 or arr.shape[3] != 3 or np.shape(index) != (arr.shape[0],):
            raise InputShapeError(
                f"candidates {arr.shape} and indices {np.shape(index)} must be (T, P, K, 3), (T,)"
            )
        if np.any(index >= arr.shape[1]) or np.any(index < -1):
            raise InputShapeError(f"an index is outside [-1, {arr.shape[1]}) for its camera")
        out.append(_pick(arr, index))
    return out


def _pick(cand: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``(T, P, K, 3)`` and ``(T,)`` rows -> ``(T, K, 3)``, ``(NaN, NaN, 0)`` at -1."""
    T, P, K = cand.shape[:3]
    out = np.full((T, K, 3), np.nan)
    out[..., 2] = 0.0
    have = np.flatnonzero(index >= 0)
    if P:
        out[have] = cand[have, index[have]]
    return out
