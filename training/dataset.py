"""Training data: motions from four sources, rendered on training subjects, stored as shards.

Sources: the motion library (seeds below pipeline.synthetic.seeds.BENCH_SEED only), the procedural
generator, user .mot files, and C3D motion capture (converted by pipeline.opensim.mocap). Each clip
is rendered on one or more uniform variants of one base subject; each base subject belongs to
one split (``seed % 10``: 0-7 train, 8 val, 9 test), so a body never crosses splits, and the
split is stable however many subjects a preset has. One shard (NPZ) per base subject holds its
frames at 60 Hz, root-centred on the clean midHip (metres): the keypoints ``(N, 20, 3)`` and
the markers ``(N, 43, 3)``, with per-clip offsets, height, mass and source. Windows (1 s, 50%
overlap) are cut at load time and never cross a clip boundary. Each rendered clip may get a
keypoint placement (training.placement), drawn from ``placements``: the keypoints move in
their segments' frames, the markers do not. ``dataset.json`` lists every
clip, for the model card and the benchmark-disjointness check.
"""

from __future__ import annotations

import multiprocessing
import zlib
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Final

import numpy as np

from pipeline.io.atomic import atomic_path, write_json_atomic
from pipeline.markers import KEYPOINTS, ROOT
from pipeline.synthetic.motions import MOTIONS, generate_motion
from pipeline.synthetic.seeds import BENCH_SEED
from pipeline.trajectories import Coordinates
from training.placement import check_mix, draw_offsets
from training.procedural import ProceduralConfig, procedural_motion
from training.sources import convert_c3d, read_coordinates
from training.subjects import UNIFORM_SCALES, make_body_subject, render
from training.windows import DatasetError, WindowSet

SPLITS: Final[tuple[str, ...]] = ("train", "val", "test")
FORMAT_VERSION: Final[int] = 1
Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class DatasetConfig:
    n_subjects: int = 20
    subject_seed_start: int = 0
    #: Library clips per motion (every motion, static included, unless ``library_motions``).
    library_clips_per_motion: int = 8
    library_motions: tuple[str, ...] = ()
    library_seed_start: int = 0
    procedural_clips: int = 100
    procedural_duration_s: float = 10.0
    procedural_seed_start: int = 0
    mot_files: tuple[str, ...] = ()
    c3d_files: tuple[str, ...] = ()
    #: External recordings are cut into chunks this long, each rendered on its own subject.
    chunk_s: float = 10.0
    #: Uniform variants (of UNIFORM_SCALES) each clip is rendered on; the paper uses all 5.
    renders_per_clip: int = 1
    #: Variants each external (real mocap) clip is rendered on; 0: ``renders_per_clip``.
    #: Real motion is scarce, so the small preset renders it on all five.
    external_renders_per_clip: int = 0
    #: Keypoint placements drawn per rendered clip, as (name, share): "none" (ours),
    #: "random" or a training/placements file (see training.placement); () = ours only.
    placements: tuple[tuple[str, float], ...] = ()
    rate_hz: float = 60.0
    window_frames: int = 60
    stride_frames: int = 30
    seed: int = 0
    workers: int = 2

    def check(self) -> None:
        ends = (
            self.library_seed_start + self.library_clips_per_motion,
            self.subject_seed_start + self.n_subjects,
            self.procedural_seed_start + self.procedural_clips,
        )
        if min(self.library_seed_start, self.subject_seed_start, self.procedural_seed_start) < 0:
            raise DatasetError("seed starts must be >= 0")
        if max(ends) > BENCH_SEED:
            raise DatasetError(
                f"training seeds must stay below the benchmark's {BENCH_SEED}; "
                "lower the seed starts or counts"
            )
        bad = [m for m in self.library_motions if m not in MOTIONS]
        if bad:
            raise DatasetError(f"unknown library motions {bad}; choose from {', '.join(MOTIONS)}")
        renders = (self.renders_per_clip, self.external_renders_per_clip or 1)
        if not all(1 <= r <= len(UNIFORM_SCALES) for r in renders):
            raise DatasetError(
                f"renders_per_clip and external_renders_per_clip must be 1-{len(UNIFORM_SCALES)}"
            )
        check_mix(self.placements)
        if self.n_subjects < 1 or self.window_frames < 2 or self.stride_frames < 1:
            raise DatasetError("need n_subjects >= 1, window_frames >= 2, stride_frames >= 1")


@dataclass(frozen=True)
class Clip:
    """One motion clip and where it is rendered. source: library | procedural | mot | c3d."""

    source: str
    name: str
    seed: int
    subject: int
    uniforms: tuple[float, ...]
    start_s: float = 0.0
    duration_s: float | None = None


def split_of(subject_seed: int) -> str:
    r = subject_seed % 10
    return "train" if r < 8 else "val" if r == 8 else "test"


def subject_seeds(config: DatasetConfig) -> list[int]:
    return list(range(config.subject_seed_start, config.subject_seed_start + config.n_subjects))


def _external_clips(config: DatasetConfig, durations: dict[str, float]) -> list[tuple]:
    out = []
    for source, files in (("mot", config.mot_files), ("c3d", config.c3d_files)):
        for f in files:
            total = durations[f]
            n = max(int(np.ceil(total / config.chunk_s - 1e-9)), 1)
            for k in range(n):
                out.append((source, f, k, k * config.chunk_s, min(config.chunk_s, total)))
    return out


def plan_clips(config: DatasetConfig, durations: dict[str, float] | None = None) -> list[Clip]:
    """Every clip with its subject and variants; deterministic in ``config``.

    durations: seconds of each external file (mot/c3d) after conversion.
    """
    config.check()
    raw: list[tuple] = []
    motions = config.library_motions or tuple(MOTIONS)
    for m in motions:
        for k in range(config.library_clips_per_motion):
            raw.append(("library", m, config.library_seed_start + k, 0.0, None))
    for k in range(config.procedural_clips):
        seed = config.procedural_seed_start + k
        raw.append(("procedural", "procedural", seed, 0.0, config.procedural_duration_s))
    raw += _external_clips(config, durations or {})
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 0xC11B]))
    subjects = subject_seeds(config)
    order = rng.permutation(len(raw))
    clips: list[Clip | None] = [None] * len(raw)
    for i, k in enumerate(order):
        source, name, seed, start, dur = raw[k]
        external = source in ("mot", "c3d") and config.external_renders_per_clip
        n = config.external_renders_per_clip if external else config.renders_per_clip
        uniforms = rng.choice(UNIFORM_SCALES, size=n, replace=False)
        clips[k] = Clip(
            source,
            name,
            int(seed),
            subjects[i % len(subjects)],
            tuple(float(u) for u in sorted(uniforms)),
            float(start),
            dur,
        )
    return [c for c in clips if c is not None]


def _clip_coordinates(clip: Clip, config: DatasetConfig, converted: dict[str, str]) -> Coordinates:
    if clip.source == "library":
        return generate_motion(clip.name, None, config.rate_hz, clip.seed).coordinates
    if clip.source == "procedural":
        cfg = ProceduralConfig(duration_s=clip.duration_s or 10.0, rate_hz=config.rate_hz)
        return procedural_motion(clip.seed, cfg)
    full = read_coordinates(converted[clip.name], config.rate_hz)
    a = int(round(clip.start_s * config.rate_hz))
    b = a + int(round((clip.duration_s or 0.0) * config.rate_hz)) + 1
    return Coordinates(full.names, full.values[a:b], full.times[a:b] - full.times[a])


def _placement_rng(config: DatasetConfig, clip: Clip, uniform: float) -> np.random.Generator:
    """The same clip on the same variant always gets the same placement."""
    key = zlib.crc32(f"{clip.source}:{clip.name}:{clip.start_s:.3f}".encode())
    parts = [config.seed, clip.subject, clip.seed, key, int(round(uniform * 100)), 0x91AC]
    return np.random.default_rng(np.random.SeedSequence(parts))


def render_clips(
    subject_seed: int, clips: list[Clip], config: DatasetConfig, converted: dict[str, str]
) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Every clip of one base subject: root-centred keypoints ``(N, 20, 3)``, markers
    ``(N, 43, 3)`` (float32, metres) and one metadata dict per rendered clip."""
    kps, mks, meta = [], [], []
    root_i = KEYPOINTS.index(ROOT)
    for clip in clips:
        coords = _clip_coordinates(clip, config, converted)
        if coords.values.shape[0] < config.window_frames:
            continue
        for u in clip.uniforms:
            subject = make_body_subject(subject_seed, u)
            placement, offsets = draw_offsets(config.placements, _placement_rng(config, clip, u))
            kp, mk = render(subject, coords, offsets)
            root = kp[:, root_i : root_i + 1]
            kps.append((kp - root).astype(np.float32))
            mks.append((mk - root).astype(np.float32))
            meta.append(
                {
                    **asdict(clip),
                    "uniform": u,
                    "placement": placement,
                    "height_m": subject.height_m,
                    "mass_kg": subject.mass_kg,
                    "frames": int(kp.shape[0]),
                }
            )
    empty = np.zeros((0, 0, 3), np.float32)
    return (np.concatenate(kps) if kps else empty), (np.concatenate(mks) if mks else empty), meta


def _render_subject(
    subject_seed: int,
    clips: list[Clip],
    config: DatasetConfig,
    converted: dict[str, str],
    out: Path,
) -> dict:
    """Worker: every clip of one base subject -> one shard; returns its summary."""
    kp, mk, meta = render_clips(subject_seed, clips, config, converted)
    lengths = [m["frames"] for m in meta]
    path = out / "shards" / f"subject_{subject_seed:06d}.npz"
    with atomic_path(path) as tmp:
        np.savez(
            tmp,
            keypoints=kp,
            markers=mk,
            offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            height_m=np.array([m["height_m"] for m in meta], np.float32),
            mass_kg=np.array([m["mass_kg"] for m in meta], np.float32),
        )
    return {
        "subject": subject_seed,
        "split": split_of(subject_seed),
        "shard": path.name,
        "frames": int(sum(lengths)),
        "clips": meta,
    }


def synthesize_split(config: DatasetConfig, split: str) -> WindowSet:
    """One split of a library + procedural config, in memory (no shards, one process); the
    benchmark's test set. External files are left out (a fresh clone has none), and so are
    placements: the test set keeps our keypoint placement (bench enhancers has its own)."""
    cfg = replace(config, mot_files=(), c3d_files=(), placements=())
    clips = plan_clips(cfg)
    kps, mks, hs, ms, starts, sources = [], [], [], [], [], []
    base = 0
    for s in subject_seeds(cfg):
        if split_of(s) != split:
            continue
        kp, mk, meta = render_clips(s, [c for c in clips if c.subject == s], cfg, {})
        a = 0
        for m in meta:
            n = m["frames"]
            st = np.arange(0, n - cfg.window_frames + 1, cfg.stride_frames) + base + a
            starts.append(st)
            sources += [f"{m['source']}:{m['name']}"] * st.size
            hs.append(np.full(n, m["height_m"], np.float32))
            ms.append(np.full(n, m["mass_kg"], np.float32))
            a += n
        if meta:
            kps.append(kp)
            mks.append(mk)
            base += kp.shape[0]
    if not kps:
        raise DatasetError(f"split {split!r} is empty for this config; use more subjects")
    return WindowSet(
        np.concatenate(kps),
        np.concatenate(mks),
        np.concatenate(hs),
        np.concatenate(ms),
        np.concatenate(starts).astype(np.int64),
        cfg.window_frames,
        tuple(sources),
    )


class _Inline:
    """workers=1: run jobs in this process (no start-up cost; what the tests use)."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Callable, *args: object) -> Future:
        future: Future = Future()
        future.set_result(fn(*args))
        return future


def _pool(workers: int) -> ProcessPoolExecutor | _Inline:
    if workers <= 1:
        return _Inline()
    # spawn: OpenSim's process-global state does not survive fork reliably
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def build(config: DatasetConfig, out_dir: Path | str, progress: Progress | None = None) -> dict:
    """Synthesize every shard into ``out_dir`` (parallel over ``config.workers`` processes)
    and write ``dataset.json``; returns that summary."""
    config.check()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    converted: dict[str, str] = {}
    durations: dict[str, float] = {}
    for f in config.mot_files:
        converted[f] = f
        coords = read_coordinates(f, config.rate_hz)
        durations[f] = float(coords.times[-1])
    if config.c3d_files:
        with _pool(config.workers) as pool:
            jobs = [pool.submit(convert_c3d, f, out) for f in config.c3d_files]
            for i, job in enumerate(as_completed(jobs)):
                src, mot, seconds = job.result()
                converted[src], durations[src] = mot, seconds
                if progress:
                    progress(i + 1, len(jobs), f"mocap {Path(src).name}")
    clips = plan_clips(config, durations)
    by_subject: dict[int, list[Clip]] = {s: [] for s in subject_seeds(config)}
    for c in clips:
        by_subject[c.subject].append(c)
    shards = []
    with _pool(config.workers) as pool:
        jobs = [
            pool.submit(_render_subject, s, cs, config, converted, out)
            for s, cs in by_subject.items()
        ]
        for i, job in enumerate(as_completed(jobs)):
            shards.append(job.result())
            if progress:
                progress(i + 1, len(jobs), "render")
    shards.sort(key=lambda s: s["subject"])
    summary = {
        "format": FORMAT_VERSION,
        "config": asdict(config),
        "shards": shards,
        "frames": {s: sum(x["frames"] for x in shards if x["split"] == s) for s in SPLITS},
        "hours": sum(x["frames"] for x in shards) / config.rate_hz / 3600.0,
    }
    write_json_atomic(out / "dataset.json", summary, indent=1)
    return summary
