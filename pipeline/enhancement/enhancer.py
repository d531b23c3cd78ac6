"""Marker enhancement: video keypoints -> 43 anatomical markers (OpenCap contract).

Each registry enhancer has a body model (its feature set's keypoints -> 35 markers; v0.3's
``body-15`` by default, see pipeline.markers.FEATURE_SETS) and an arm model (7 keypoints -> 8
markers). For each: subtract the hip midpoint, divide by height, append height and mass,
standardize with the model's mean/std, run ``[1, T, F]``, then undo the height and root
normalization on the output. The feature set comes from the enhancer (manifest ``features``,
or a model folder's card.json) and is checked against its files in :func:`check_contract`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import onnxruntime as ort

from models.registry import ModelEntry, load_registry
from pipeline.enhancement.choice import resolve_enhancer
from pipeline.errors import (
    FeatureSetError,
    InsufficientDataError,
    MissingKeypointsError,
    ModelAssetError,
    SubjectError,
)
from pipeline.filtering.gaps import fill_short_gaps, find_runs
from pipeline.markers import (
    ANATOMICAL_MARKERS,
    ARM_FEATURES,
    ARM_RESPONSES,
    BODY_RESPONSES,
    DEFAULT_FEATURES,
    ROOT_PAIR,
    feature_set,
)
from pipeline.model_assets import registry_errors
from pipeline.onnx_providers import providers
from pipeline.stage_configs import (
    DEFAULT_ENHANCER,
    EnhancerConfig,
)
from pipeline.subject_limits import HEIGHT_RANGE_M, MASS_RANGE_KG
from pipeline.trajectories import MarkerTrajectories

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SubModel:
    """One ONNX sub-model with its feature standardization."""

    features: tuple[str, ...]
    responses: tuple[str, ...]
    session: ort.InferenceSession
    mean: np.ndarray
    std: np.ndarray

    def run(
        self, positions: np.ndarray, root: np.ndarray, height_m: float, mass_kg: float
    ) -> np.ndarray:
        """``(T, F, 3)`` finite keypoints and ``(T, 1, 3)`` root, metres -> ``(T, R, 3)``."""
        n_frames = positions.shape[0]
        rel = ((positions - root) / height_m).reshape(n_frames, -1)
        extra = np.tile([height_m, mass_kg], (n_frames, 1))
        x = (np.concatenate([rel, extra], axis=1) - self.mean) / self.std
        name = self.session.get_inputs()[0].name
        y = self.session.run(None, {name: x[None].astype(np.float32)})[0][0]
        expected = (n_frames, 3 * len(self.responses))
        if y.shape != expected:
            raise ModelAssetError(f"enhancer returned shape {y.shape}, expected {expected}")
        return y.reshape(n_frames, len(self.responses), 3).astype(float) * height_m + root


@dataclass(frozen=True)
class Enhancer:
    name: str
    version: str
    body: SubModel
    arm: SubModel
    #: The body's feature set (pipeline.markers.FEATURE_SETS).
    features: str = DEFAULT_FEATURES

    @property
    def keypoints(self) -> tuple[str, ...]:
        """Every keypoint it reads (body's, then arm's, then the root pair), once each."""
        return tuple(dict.fromkeys(self.body.features + self.arm.features + ROOT_PAIR))


@dataclass(frozen=True)
class EnhancementResult:
    """markers: the 43 anatomical markers; NaN on frames that could not be enhanced.

    valid: ``(T,)`` True where every marker was predicted. segments: the ``(start, stop)``
    runs of frames each sub-model was run on. filled_frames: frames where at least one
    keypoint was interpolated first.
    """

    markers: MarkerTrajectories
    valid: np.ndarray
    segments: dict[str, list[tuple[int, int]]]
    filled_frames: np.ndarray
    model: str
    version: str
    config: EnhancerConfig = field(default_factory=EnhancerConfig)
    #: The enhancer's body feature set.
    features: str = DEFAULT_FEATURES

    @property
    def invalid_frames(self) -> np.ndarray:
        return np.flatnonzero(~self.valid)


def needed_keypoints(name: str) -> tuple[str, ...]:
    """The keypoints registry enhancer ``name`` reads (its feature set's, the arm's, the
    root pair), from its manifest entry alone."""
    entry = load_registry().get(name, kind="enhancer")
    return tuple(dict.fromkeys(feature_set(entry_features(entry)) + ARM_FEATURES + ROOT_PAIR))


def derived_inputs(name: str, layout: str) -> tuple[str, ...]:
    """The keypoints enhancer ``name`` needs that ``layout`` derives rather than detects
    (BlazePose's small toes for a ``body-15`` enhancer; none for ``body-13-no-small-toe``)."""
    from pipeline.pose.layouts import get_layout

    derived = {n for n, _ in get_layout(layout).derived}
    return tuple(n for n in needed_keypoints(name) if n in derived)


@lru_cache(maxsize=16)
def _session(path: str, threads: int) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(path, sess_options=opts, providers=providers())


def check_contract(label: str, features: str, sub: SubModel) -> None:
    """Raise FeatureSetError unless ``sub``'s ONNX input, output and mean/std widths are the
    ones its keypoints and markers give (3 per keypoint + height and mass in, 3 per marker out).
    ``label``: "<enhancer>/<part>" for the message; ``features``: the declared set's name."""
    n_in, n_out = 3 * len(sub.features) + 2, 3 * len(sub.responses)
    declared = f"feature set {features!r} ({len(sub.features)} keypoints)"
    if sub.mean.shape != (n_in,) or sub.std.shape != (n_in,):
        raise FeatureSetError(
            f"{label}: mean/std have {sub.mean.shape}/{sub.std.shape} values, but {declared} "
            f"needs {n_in}; declare the feature set the model was trained with"
        )
    onnx_in = sub.session.get_inputs()[0].shape[-1]
    onnx_out = sub.session.get_outputs()[0].shape[-1]
    if isinstance(onnx_in, int) and onnx_in != n_in:
        raise FeatureSetError(
            f"{label}: model.onnx takes {onnx_in} inputs, but {declared} needs {n_in}; "
            "declare the feature set the model was trained with"
        )
    if isinstance(onnx_out, int) and onnx_out != n_out:
        raise FeatureSetError(f"{label}: model.onnx returns {onnx_out} values, expected {n_out}")


def sub_model(
    label: str,
    features: str,
    part: str,
    session: ort.InferenceSession,
    mean_path: Path,
    std_path: Path,
) -> SubModel:
    """The ``body`` (keypoints of feature set ``features``) or ``arm`` sub-model, checked."""
    keypoints, responses = (
        (feature_set(features), BODY_RESPONSES) if part == "body" else (ARM_FEATURES, ARM_RESPONSES)
    )
    mean = np.load(mean_path, allow_pickle=False).astype(float)
    std = np.load(std_path, allow_pickle=False).astype(float)
    sub = SubModel(keypoints, responses, session, mean, std)
    check_contract(f"{label}/{part}", features, sub)
    return sub


@registry_errors()
def load_enhancer(name: str = DEFAULT_ENHANCER, intra_op_threads: int = 1) -> Enhancer:
    """Load a registry enhancer; ONNX sessions are cached per process."""
    entry = load_registry().get(name, kind="enhancer")
    features = entry_features(entry)
    parts = {
        part: sub_model(
            entry.name,
            features,
            part,
            _session(str(Path(entry.file(f"{part}/model.onnx"))), intra_op_threads),
            entry.file(f"{part}/mean.npy"),
            entry.file(f"{part}/std.npy"),
        )
        for part in ("body", "arm")
    }
    return Enhancer(entry.name, entry.version, parts["body"], parts["arm"], features)


def entry_features(entry: ModelEntry) -> str:
    """A registry enhancer's feature set: its manifest ``features``, else v0.3's."""
    return entry.features or DEFAULT_FEATURES


def _validate(
    keypoints: MarkerTrajectories, needed: tuple[str, ...], height_m: float, mass_kg: float
) -> None:
    missing = [n for n in needed if n not in keypoints.names]
    if missing:
        raise MissingKeypointsError(
            f"the enhancer needs keypoints {', '.join(missing)}, which the input lacks "
            f"(it has: {', '.join(keypoints.names)})"
        )
    if not HEIGHT_RANGE_M[0] <= height_m <= HEIGHT_RANGE_M[1]:
        raise SubjectError(
            f"height {height_m} m is outside {HEIGHT_RANGE_M[0]}–{HEIGHT_RANGE_M[1]} m; "
            "give the subject's height in metres (e.g. 1.75)"
        )
    if not MASS_RANGE_KG[0] <= mass_kg <= MASS_RANGE_KG[1]:
        raise SubjectError(
            f"mass {mass_kg} kg is outside {MASS_RANGE_KG[0]:g}–{MASS_RANGE_KG[1]:g} kg; "
            "give the subject's mass in kilograms"
        )


def enhance(
    keypoints: MarkerTrajectories,
    height_m: float,
    mass_kg: float,
    config: EnhancerConfig | None = None,
    layout: str | None = None,
) -> EnhancementResult:
    """Keypoints ``(T, 20, 3)`` (by name, metres, Y up) -> 43 anatomical markers ``(T, 43, 3)``.
    ``layout``: the 2D pose layout the keypoints came from, for ``config.model`` 'auto'.

    Short keypoint gaps are interpolated; frames still missing a needed keypoint give NaN
    markers, and each valid run of frames is enhanced on its own, because one NaN fed to an
    LSTM poisons every later frame.
    """
    config = config or EnhancerConfig()
    enhancer = load_enhancer(resolve_enhancer(config.model, layout), config.intra_op_threads)
    names = enhancer.keypoints
    _validate(keypoints, names, height_m, mass_kg)
    n_frames = keypoints.n_frames
    max_gap = int(round(config.max_gap_s * keypoints.rate_hz))

    raw = keypoints.select(names).positions.reshape(n_frames, -1)
    filled, was_filled = fill_short_gaps(raw, max_gap)
    pos = filled.reshape(n_frames, len(names), 3)
    hips = pos[:, [names.index(ROOT_PAIR[0]), names.index(ROOT_PAIR[1])]]
    root = hips.mean(axis=1, keepdims=True)

    out = np.full((n_frames, len(ANATOMICAL_MARKERS), 3), np.nan)
    valid = np.ones(n_frames, dtype=bool)
    segments: dict[str, list[tuple[int, int]]] = {}
    offset = 0
    for part, sub in (("body", enhancer.body), ("arm", enhancer.arm)):
        idx = [names.index(n) for n in sub.features]
        ok = np.isfinite(pos[:, idx]).all(axis=(1, 2)) & np.isfinite(root[:, 0]).all(axis=1)
        runs = find_runs(ok)
        n_ok = int(ok.sum())
        if n_ok < config.min_valid_frames:
            raise InsufficientDataError(
                f"only {n_ok} of {n_frames} frames have every {part} keypoint "
                f"({', '.join(sub.features)}); the enhancer needs at least "
                f"{config.min_valid_frames}. Check occlusions or the keypoint names."
            )
        for a, b in runs:
            out[a:b, offset : offset + len(sub.responses)] = sub.run(
                pos[a:b, idx], root[a:b], height_m, mass_kg
            )
        segments[part] = runs
        valid &= ok
        offset += len(sub.responses)
    if not valid.all():
        log.info("enhancer: %d of %d frames invalid", int((~valid).sum()), n_frames)
    markers = MarkerTrajectories(ANATOMICAL_MARKERS, out, keypoints.rate_hz, keypoints.times)
    return EnhancementResult(
        markers=markers,
        valid=valid,
        segments=segments,
        filled_frames=np.flatnonzero(was_filled.any(axis=1)),
        model=enhancer.name,
        version=enhancer.version,
        config=config,
        features=enhancer.features,
    )
