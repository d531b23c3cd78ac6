"""Augmentation and normalization of training windows (Falisse et al. II-B).

Rotations: each window is seen in 8 orientations, 6 about the vertical (60 degrees apart, from
a per-window random offset) and 2 uniformly random 3D ones; index ``r`` in 0..7 picks one, and
the same (window, r) always gets the same rotation. Then, on the keypoints only: left/right
swaps on a few frames (pose estimators mislabel sides), Gaussian noise (18 mm per axis), and
short dropouts filled as the runtime fills them (pipeline.filtering.gaps, cubic, <= 0.2 s).
Finally the runtime's normalization: root = mean of the noisy hips, subtract it, divide by
height, append height and mass; inputs are then standardized with the training set's
mean/std, outputs are left in height units (the runtime multiplies them by height and adds
the root back).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.filtering.gaps import fill_short_gaps
from pipeline.markers import (
    ANATOMICAL_MARKERS,
    ARM_FEATURES,
    ARM_RESPONSES,
    BODY_FEATURES,
    BODY_RESPONSES,
    DEFAULT_FEATURES,
    FOOT_MARKERS,
    ROOT_PAIR,
    feature_set,
    indices,
)

N_ROTATIONS: Final[int] = 8
#: Left/right keypoint pairs a pose estimator may swap, by limb group.
_SWAP_GROUPS: Final[dict[str, tuple[str, ...]]] = {
    "legs": ("Hip", "Knee", "Ankle", "Heel", "SmallToe", "BigToe"),
    "arms": ("Shoulder", "Elbow", "Wrist"),
    "all": ("Hip", "Knee", "Ankle", "Heel", "SmallToe", "BigToe", "Shoulder", "Elbow", "Wrist"),
}


@dataclass(frozen=True)
class Part:
    """A sub-model's keypoints in and markers out."""

    name: str
    features: tuple[str, ...]
    responses: tuple[str, ...]

    @property
    def n_inputs(self) -> int:
        return 3 * len(self.features) + 2

    @property
    def n_outputs(self) -> int:
        return 3 * len(self.responses)

    def output_weights(self, foot_weight: float) -> np.ndarray:
        """``(3R,)`` loss weight per output: ``foot_weight`` on FOOT_MARKERS, 1 elsewhere."""
        w = np.array([foot_weight if r in FOOT_MARKERS else 1.0 for r in self.responses])
        return np.repeat(w, 3)


PARTS: Final[dict[str, Part]] = {
    "body": Part("body", BODY_FEATURES, BODY_RESPONSES),
    "arm": Part("arm", ARM_FEATURES, ARM_RESPONSES),
}


def part_for(name: str, features: str = DEFAULT_FEATURES) -> Part:
    """The ``body`` or ``arm`` part; the body's keypoints are feature set ``features``
    (pipeline.markers.FEATURE_SETS), the arm's are always ARM_FEATURES."""
    if name == "body":
        return Part("body", feature_set(features), BODY_RESPONSES)
    return PARTS[name]


@dataclass(frozen=True)
class AugmentConfig:
    noise_mm: float = 18.0
    #: Fraction of windows with one keypoint missing for a few frames, then filled.
    dropout_prob: float = 0.1
    max_gap_frames: int = 12
    #: Fraction of windows with a few frames of left/right swapped keypoints.
    swap_prob: float = 0.05
    max_swap_frames: int = 3
    rotations: int = N_ROTATIONS


def rotation_matrices(window_ids: np.ndarray, rot: np.ndarray, seed: int) -> np.ndarray:
    """``(B,)`` window ids and rotation indices 0..7 -> ``(B, 3, 3)`` rotation matrices.

    r < 6: about +Y by ``60 r`` degrees plus the window's offset in [0, 60); r = 6, 7: random.
    """
    out = np.empty((window_ids.size, 3, 3))
    for k, (w, r) in enumerate(zip(window_ids.tolist(), rot.tolist(), strict=True)):
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(w), 0xA0]))
        offset = rng.uniform(0.0, 60.0)
        if r < 6:
            out[k] = Rotation.from_euler("y", 60.0 * r + offset, degrees=True).as_matrix()
        else:
            out[k] = Rotation.random(2, random_state=rng)[r - 6].as_matrix()
    return out


def rotate(points: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """``(B, T, N, 3)`` points about the origin (the root) by ``(B, 3, 3)``."""
    return np.einsum("bij,btnj->btni", rotations, points)


def swap_left_right(kp: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """Swap R*/L* keypoints of one limb group on up to ``max_swap_frames`` consecutive frames
    of a ``swap_prob`` fraction of windows. kp: ``(B, T, 20, 3)`` (KEYPOINTS order)."""
    out = kp.copy()
    n_frames = kp.shape[1]
    for b in np.flatnonzero(rng.random(kp.shape[0]) < cfg.swap_prob):
        group = _SWAP_GROUPS[list(_SWAP_GROUPS)[rng.integers(len(_SWAP_GROUPS))]]
        right = indices(tuple("R" + g for g in group))
        left = indices(tuple("L" + g for g in group))
        length = int(rng.integers(1, cfg.max_swap_frames + 1))
        a = int(rng.integers(0, n_frames - length + 1))
        out[b, a : a + length, right] = kp[b, a : a + length, left]
        out[b, a : a + length, left] = kp[b, a : a + length, right]
    return out


def drop_and_fill(kp: np.ndarray, rng: np.random.Generator, cfg: AugmentConfig) -> np.ndarray:
    """In a ``dropout_prob`` fraction of windows, remove one keypoint for 1..max_gap_frames
    interior frames and fill the gap as pipeline.enhancement.enhancer does (fill_short_gaps,
    cubic)."""
    out = kp.copy()
    n_frames = kp.shape[1]
    if n_frames < 4:
        return out
    for b in np.flatnonzero(rng.random(kp.shape[0]) < cfg.dropout_prob):
        j = int(rng.integers(kp.shape[2]))
        length = int(rng.integers(1, min(cfg.max_gap_frames, n_frames - 2) + 1))
        a = int(rng.integers(1, n_frames - length))
        column = out[b, :, j].copy()
        column[a : a + length] = np.nan
        out[b, :, j], _ = fill_short_gaps(column, cfg.max_gap_frames)
    return out


def add_noise(kp: np.ndarray, noise_mm: float, rng: np.random.Generator) -> np.ndarray:
    return kp + rng.normal(0.0, noise_mm * 1e-3, kp.shape) if noise_mm > 0 else kp.copy()


def normalize(
    kp: np.ndarray, markers: np.ndarray, height_m: np.ndarray, mass_kg: np.ndarray, part: Part
) -> tuple[np.ndarray, np.ndarray]:
    """The runtime's normalization, batched. kp ``(B, T, 20, 3)``, markers ``(B, T, 43, 3)``,
    height/mass ``(B,)`` -> inputs ``(B, T, 3F + 2)`` and targets ``(B, T, 3R)``."""
    hips = kp[:, :, indices(ROOT_PAIR)]
    root = hips.mean(axis=2, keepdims=True)
    h = height_m[:, None, None, None]
    b, t = kp.shape[:2]
    rel = ((kp[:, :, indices(part.features)] - root) / h).reshape(b, t, -1)
    extra = np.broadcast_to(np.stack([height_m, mass_kg], axis=1)[:, None, :], (b, t, 2))
    x = np.concatenate([rel, extra], axis=2)
    resp = markers[:, :, indices(part.responses, ANATOMICAL_MARKERS)]
    y = ((resp - root) / h).reshape(b, t, -1)
    return x, y


def denormalize(
    y: np.ndarray, kp_noisy: np.ndarray, height_m: np.ndarray, n_markers: int
) -> np.ndarray:
    """Inverse of the target normalization: ``(B, T, 3R)`` -> ``(B, T, R, 3)`` metres."""
    root = kp_noisy[:, :, indices(ROOT_PAIR)].mean(axis=2, keepdims=True)
    b, t = y.shape[:2]
    return y.reshape(b, t, n_markers, 3) * height_m[:, None, None, None] + root


@dataclass(frozen=True)
class Batch:
    x: np.ndarray  # (B, T, 3F + 2), not yet standardized
    y: np.ndarray  # (B, T, 3R), height units, root-relative
    keypoints: np.ndarray  # (B, T, 20, 3) the noisy keypoints the model saw
    markers: np.ndarray  # (B, T, 43, 3) true markers, same frame
    height_m: np.ndarray


def make_batch(
    kp: np.ndarray,
    markers: np.ndarray,
    height_m: np.ndarray,
    mass_kg: np.ndarray,
    window_ids: np.ndarray,
    rot: np.ndarray,
    part: Part,
    cfg: AugmentConfig,
    rng: np.random.Generator,
    seed: int = 0,
) -> Batch:
    """Rotate, corrupt the keypoints, normalize. ``rot`` are rotation indices (see module)."""
    r = rotation_matrices(window_ids, rot, seed)
    kp_r, mk_r = rotate(kp, r), rotate(markers, r)
    noisy = drop_and_fill(add_noise(swap_left_right(kp_r, rng, cfg), cfg.noise_mm, rng), rng, cfg)
    x, y = normalize(noisy, mk_r, height_m, mass_kg, part)
    return Batch(x.astype(np.float32), y.astype(np.float32), noisy, mk_r, height_m)


def fit_standardizer(x: np.ndarray, min_std: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and std over ``(..., F)`` samples; std floored to stay invertible."""
    flat = x.reshape(-1, x.shape[-1]).astype(np.float64)
    return flat.mean(axis=0), np.maximum(flat.std(axis=0), min_std)
