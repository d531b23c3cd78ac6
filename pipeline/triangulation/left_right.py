"""Left/right labelling of each view, checked against the other views and fixed.

Detectors label a person seen from behind as if seen from the front, so a view's left and
right keypoints trade places for a stretch of frames. Per camera and frame, the view's
lateral keypoints are compared, as labelled and swapped, with where the other views put them:

- with three cameras or more, against the points triangulated from the other cameras and
  projected into this one;
- with two, by the pair's reprojection error with one view swapped; the camera swapped is the
  one whose keypoints jump at the stretch's edges (a swap is a jump in the view that made it).

A frame is swapped when swapping makes the view agree ``min_gain`` times better (and by
``min_gain_px``); a frame with no clear answer (both sides overlap in the image, or too few
keypoints) takes its neighbours' answer when both agree, so decisions hold over time. A
swapped view also misleads the check of the others, so each pass swaps only the surest camera
per frame and the next pass checks again without it.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from pipeline.camera import Camera
from pipeline.filtering.gaps import find_runs
from pipeline.markers import KEYPOINTS
from pipeline.stage_configs import LeftRightConfig
from pipeline.triangulation.dlt import triangulate


def mirror_indices(names: Sequence[str] = KEYPOINTS) -> np.ndarray:
    """``(K,)`` index of each keypoint's left/right partner (itself on the midline)."""
    index = {n: i for i, n in enumerate(names)}
    out = np.arange(len(names))
    for i, n in enumerate(names):
        if n[:1] in "RL" and n[1:2].isupper():
            partner = ("L" if n[0] == "R" else "R") + n[1:]
            out[i] = index.get(partner, i)
    return out


def _median_px(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(T, k, 2)`` x2 -> ``(T,)`` median distance over the keypoints seen in both (NaN)."""
    d = np.linalg.norm(a - b, axis=-1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a frame with no keypoint: NaN
        return np.nanmedian(d, axis=1)


def _nanmedian(values: np.ndarray) -> np.ndarray:
    """``(T, k)`` -> ``(T,)`` median of the finite values (NaN where none)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(values, axis=1)


def _decide(as_is: np.ndarray, swapped: np.ndarray, cfg: LeftRightConfig) -> np.ndarray:
    """``(T,)`` errors as labelled and swapped -> ``(T,)`` bool: swap this frame."""
    clear_swap = (swapped * cfg.min_gain < as_is) & (as_is - swapped > cfg.min_gain_px)
    clear_keep = (as_is * cfg.min_gain < swapped) | (swapped - as_is > cfg.min_gain_px)
    state = np.where(clear_swap, 1, np.where(clear_keep & ~clear_swap, -1, 0))
    known = np.flatnonzero(state != 0)
    if known.size == 0:
        return np.zeros(len(state), dtype=bool)
    # An unclear frame follows its nearest clear neighbours when both sides agree.
    prev = np.searchsorted(known, np.arange(len(state)), side="right") - 1
    nxt = np.searchsorted(known, np.arange(len(state)), side="left")
    before = np.where(prev >= 0, state[known[np.clip(prev, 0, None)]], 0)
    after = np.where(nxt < known.size, state[known[np.clip(nxt, None, known.size - 1)]], 0)
    filled = np.where((state == 0) & (before == after), before, state)
    return filled == 1


def _jump(uv: np.ndarray, a: int, b: int, mirror: np.ndarray) -> float:
    """How much better a swap of frames ``[a, b)`` fits the neighbouring frames (px)."""
    gain = 0.0
    for inside, outside in ((a, a - 1), (b - 1, b)):
        if 0 <= outside < len(uv):
            keep = _nanmedian(np.linalg.norm(uv[inside] - uv[outside], axis=-1)[None])[0]
            swap = _nanmedian(np.linalg.norm(uv[inside][mirror] - uv[outside], axis=-1)[None])[0]
            if np.isfinite(keep) and np.isfinite(swap):
                gain += keep - swap
    return gain


def _errors(
    kp: np.ndarray,
    uv: np.ndarray,
    cameras: Sequence[Camera],
    c: int,
    lateral: np.ndarray,
    mirror: np.ndarray,
    min_confidence: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``(T,)`` x2: how far camera ``c``'s lateral keypoints are from the other views, as
    labelled and swapped (px)."""
    C, T, K, _ = kp.shape
    if C >= 3:
        others = [o for o in range(C) if o != c]
        sub = kp[others]
        tri = triangulate(
            sub[..., :2], sub[..., 2], [cameras[o] for o in others], min_confidence, None
        )
        proj = cameras[c].project(tri.points.reshape(-1, 3)).reshape(T, K, 2)
        as_is = _median_px(uv[c][:, lateral], proj[:, lateral])
        return as_is, _median_px(uv[c][:, mirror[lateral]], proj[:, lateral])
    pair = [cameras[0], cameras[1]]
    straight = triangulate(kp[..., :2], kp[..., 2], pair, min_confidence, None)
    mirrored = kp.copy()
    mirrored[1] = kp[1][:, mirror]
    crossed = triangulate(mirrored[..., :2], mirrored[..., 2], pair, min_confidence, None)
    return (
        _nanmedian(straight.reprojection_error_px[:, lateral]),
        _nanmedian(crossed.reprojection_error_px[:, lateral]),
    )


def fix_left_right(
    keypoints: np.ndarray,
    cameras: Sequence[Camera],
    min_confidence: float,
    config: LeftRightConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(C, T, K, 3)`` synced keypoints (markerflow's 20) -> the relabelled copy and
    ``(C, T)`` bool: the frames of each camera whose left and right were swapped."""
    cfg = config or LeftRightConfig()
    kp = np.array(keypoints, dtype=float)
    C, T, K, _ = kp.shape
    mirror = mirror_indices(KEYPOINTS[:K])
    lateral = np.flatnonzero(mirror != np.arange(K))
    swapped = np.zeros((C, T), dtype=bool)
    seen = kp[..., 2] >= min_confidence
    uv = np.where(seen[..., None], kp[..., :2], np.nan)
    for _ in range(C + 1 if cfg.passes is None else cfg.passes):
        want = np.zeros((C, T), dtype=bool)
        strength = np.full((C, T), -np.inf)
        for c in range(C) if C >= 3 else (1,):
            as_is, flip = _errors(kp, uv, cameras, c, lateral, mirror, min_confidence)
            want[c] = _decide(as_is, flip, cfg)
            with np.errstate(divide="ignore", invalid="ignore"):
                strength[c] = np.where(want[c], np.log(as_is / flip), -np.inf)
        # One camera per frame and pass, the surest: a swapped view also misleads the
        # others' check, which the next pass redoes without it.
        winner = np.argmax(strength, axis=0)
        changed = False
        for c in range(C):
            for a, b in find_runs(want[c] & (winner == c)):
                target = c
                if C == 2:  # the view that jumps at the edges is the one that swapped
                    target = max((0, 1), key=lambda v: _jump(uv[v], a, b, mirror))
                kp[target, a:b] = kp[target, a:b][:, mirror]
                uv[target, a:b] = uv[target, a:b][:, mirror]
                swapped[target, a:b] ^= True
                changed = True
        if not changed:
            break
    return kp, swapped
