"""Training windows in memory: one split's frames and the 1 s windows cut from them."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.errors import PipelineError


class DatasetError(PipelineError):
    """The training data cannot be built or read."""


@dataclass(frozen=True)
class WindowSet:
    """One split in memory. keypoints ``(N, 20, 3)`` / markers ``(N, 43, 3)`` root-centred
    metres; height/mass ``(N,)`` per frame; starts ``(W,)`` first frame of each window."""

    keypoints: np.ndarray
    markers: np.ndarray
    height_m: np.ndarray
    mass_kg: np.ndarray
    starts: np.ndarray
    window_frames: int
    sources: tuple[str, ...] = field(default=())

    @property
    def n_windows(self) -> int:
        return int(self.starts.size)

    def windows(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(B, T, 20, 3)`` keypoints, ``(B, T, 43, 3)`` markers, ``(B,)`` height and mass."""
        frames = self.starts[idx][:, None] + np.arange(self.window_frames)
        first = self.starts[idx]
        return (
            self.keypoints[frames],
            self.markers[frames],
            self.height_m[first],
            self.mass_kg[first],
        )


def load_split(
    data_dir: Path | str, split: str, max_windows: int | None = None, seed: int = 0
) -> WindowSet:
    """Every window of ``split``; ``max_windows`` keeps a seeded random subset."""
    data = Path(data_dir)
    summary_path = data / "dataset.json"
    if not summary_path.is_file():
        raise DatasetError(f"{data} has no dataset.json; build it with `markerflow train data`")
    summary = json.loads(summary_path.read_text())
    cfg = summary["config"]
    win, stride = int(cfg["window_frames"]), int(cfg["stride_frames"])
    kps, mks, hs, ms, starts, sources = [], [], [], [], [], []
    base = 0
    for shard in summary["shards"]:
        if shard["split"] != split or shard["frames"] == 0:
            continue
        with np.load(data / "shards" / shard["shard"]) as z:
            kp, mk, offsets = z["keypoints"], z["markers"], z["offsets"]
            height, mass = z["height_m"], z["mass_kg"]
        lengths = np.diff(offsets)
        kps.append(kp)
        mks.append(mk)
        hs.append(np.repeat(height, lengths))
        ms.append(np.repeat(mass, lengths))
        for k, (a, n) in enumerate(zip(offsets[:-1], lengths, strict=True)):
            s = np.arange(0, n - win + 1, stride) + a + base
            starts.append(s)
            clip = shard["clips"][k]
            sources += [f"{clip['source']}:{clip['name']}"] * s.size
        base += kp.shape[0]
    if not kps:
        raise DatasetError(f"split {split!r} of {data} is empty; use more subjects")
    all_starts = np.concatenate(starts).astype(np.int64)
    keep = np.arange(all_starts.size)
    if max_windows is not None and all_starts.size > max_windows:
        keep = np.sort(np.random.default_rng(seed).choice(all_starts.size, max_windows, False))
    return WindowSet(
        np.concatenate(kps),
        np.concatenate(mks),
        np.concatenate(hs),
        np.concatenate(ms),
        all_starts[keep],
        win,
        tuple(sources[i] for i in keep),
    )
