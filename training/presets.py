"""Named end-to-end configurations: ``small`` (a 2-core CPU, < 45 min) and ``full`` (a GPU).

small: 20 subjects (16/2/2), 8 clips of each library motion, 120 procedural clips of 10 s and
any C3D/.mot given: ~30 min of motion (+2.2 min from the six CMU files, each chunk rendered on
all 5 uniform variants: 11 min), 1 variant per synthetic clip, keypoint placements mixed
(PLACEMENT_MIX);
the paper's LSTMs (4 x 128 body, 5 x 128 arm) trained in parallel, one thread each, Adam at
1e-3 (halved on a non-improving epoch) for at most 30 min, 300-batch epochs. Measured: 32 min
end to end on the 2-core machine (markerflow-lstm 0.2: data 1.7 min, training 30.2 min).
full: 200 subjects, 60 clips per motion, 3000 procedural clips (8 h), every clip on all 5
uniform variants (~50 h of frames, ~8 GB in RAM), the paper's rate (6e-5) and whole epochs
(~45k batches) on CUDA. Not run here; an estimate, at a few ms per batch on one GPU and tens
of epochs: several hours. tiny: a smoke test of the whole chain (seconds of data, a few
steps), for tests and a first check.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Final

from pipeline.errors import PipelineError
from pipeline.markers import feature_set
from training.dataset import DatasetConfig
from training.networks import ModelConfig
from training.train import TrainConfig

#: Keypoint placements of the training clips (training.placement): a quarter ours, a quarter
#: v0.3's fitted one (jittered), half random per-keypoint offsets up to 4 cm.
PLACEMENT_MIX: Final[tuple[tuple[str, float], ...]] = (
    ("none", 0.25),
    ("v03_fitted", 0.25),
    ("random", 0.5),
)


class PresetError(PipelineError):
    """An unknown preset was asked for."""


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    data: DatasetConfig
    body: TrainConfig
    arm: TrainConfig
    #: Train body and arm in two processes at once (two CPU cores).
    parallel_parts: bool = True
    #: bench enhancers --quick (True) or full after training.
    bench_quick: bool = True
    extra: dict = field(default_factory=dict)


def _small() -> Preset:
    body = TrainConfig(
        part="body",
        model=ModelConfig(arch="lstm"),
        lr=1e-3,
        max_epochs=60,
        patience=3,
        steps_per_epoch=300,
        max_minutes=30.0,
        val_windows=1024,
        threads=1,
    )
    return Preset(
        "small",
        "CPU, 2 cores, < 45 min end to end: ~35 min of synthetic motion (+ any C3D), LSTMs",
        DatasetConfig(
            n_subjects=20,
            library_clips_per_motion=8,
            procedural_clips=120,
            external_renders_per_clip=5,
            placements=PLACEMENT_MIX,
            workers=2,
        ),
        body,
        replace(body, part="arm"),
    )


def _full() -> Preset:
    body = TrainConfig(
        part="body",
        model=ModelConfig(arch="lstm"),
        lr=6e-5,
        schedule="plateau",
        max_epochs=200,
        patience=3,
        steps_per_epoch=None,
        val_windows=20000,
        threads=4,
    )
    return Preset(
        "full",
        "one GPU: ~50 h of motion on 200 subjects x 5 variants, paper LSTMs at 6e-5",
        DatasetConfig(
            n_subjects=200,
            library_clips_per_motion=60,
            procedural_clips=3000,
            renders_per_clip=5,
            placements=PLACEMENT_MIX,
            workers=8,
        ),
        body,
        replace(body, part="arm"),
        parallel_parts=False,
        bench_quick=False,
    )


def _tiny() -> Preset:
    body = TrainConfig(
        part="body",
        model=ModelConfig(arch="lstm", hidden=16, layers=1),
        lr=1e-3,
        max_epochs=2,
        steps_per_epoch=5,
        val_windows=64,
        standardize_windows=64,
        threads=1,
    )
    return Preset(
        "tiny",
        "a smoke test of the whole chain in about a minute; not a model to ship",
        DatasetConfig(
            n_subjects=10,
            library_clips_per_motion=1,
            library_motions=("walk", "squat", "supine", "static"),
            procedural_clips=6,
            procedural_duration_s=2.0,
            workers=1,
        ),
        body,
        replace(body, part="arm"),
        parallel_parts=False,
    )


PRESETS: Final[dict[str, Preset]] = {"small": _small(), "full": _full(), "tiny": _tiny()}


def with_features(preset: Preset, features: str) -> Preset:
    """``preset`` with the body trained on feature set ``features`` (FeatureSetError if unknown)."""
    feature_set(features)
    return replace(preset, body=replace(preset.body, features=features))


def get_preset(name: str) -> Preset:
    if name not in PRESETS:
        raise PresetError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
