"""Which frames the model is scaled on: the static trial's stillest window, or, in a session
with no static trial, the frames of its dynamic trials where the subject stands nearly
straight, all of them (pipeline.opensim.scaling_frames; as Pose2Sim scales on the dynamic
trial itself), with the stillest short windows as fallbacks.

The whole-trial source is a pseudo-static trial: the chosen frames one after another, each
moved rigidly onto the most upright one, so that the ScaleTool averages every marker-pair
distance over all of them and the mean pose the generic model is posed in stands. The
stillest 0.2 s of a squat is its bottom: scaled there (issue 24), six real motions went from
5.96 deg mean error with a static trial to 8.02 deg, and a squat's right foot flipped.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pipeline.errors import ScalingError, StaticTrialError
from pipeline.io.trc import read_trc
from pipeline.opensim.scaling import ScalingResult, scale_model
from pipeline.opensim.scaling_frames import (
    FrameCriteria,
    aligned_frames,
    choose_level,
    pair_distances,
    qualifying,
    typical_frames,
)
from pipeline.opensim.setup import MarkerSetFiles, markerset_files, to_model_names
from pipeline.opensim.static_window import StaticWindow, find_static_window, stillest_windows
from pipeline.stage_configs import ScalingConfig, StaticWindowConfig
from pipeline.trajectories import MarkerTrajectories

#: Window taken from a dynamic trial: short, since a moving subject is still only briefly.
DYNAMIC_WINDOW_S = 0.2


@dataclass(frozen=True)
class FrameSelection:
    """How a whole-trial source was chosen: the criteria ``level`` met (scaling_frames.LEVELS),
    and how many frames the trials had."""

    level: str
    frames_of: int


@dataclass(frozen=True)
class ScalingSource:
    """The trial scaled on, its enhanced markers, and the window of them used. A whole-trial
    source (``selection`` set) holds only its chosen frames, and its window spans them all."""

    trial: str
    kind: str
    markers: MarkerTrajectories
    window: StaticWindow
    selection: FrameSelection | None = None

    def describe(self) -> dict[str, object]:
        w = self.window
        if self.selection is not None:
            return {
                "trial": self.trial,
                "kind": self.kind,
                "method": "whole trial",
                "level": self.selection.level,
                "frames": w.stop - w.start,
                "frames_of": self.selection.frames_of,
            }
        return {
            "method": "window",
            "trial": self.trial,
            "kind": self.kind,
            "start_s": w.start_s,
            "end_s": w.end_s,
            "frames": w.stop - w.start,
            "motion_mm": w.motion_mm,
            "threshold_mm": w.threshold_mm if w.threshold_mm != float("inf") else None,
        }


def scaling_sources(
    static: Path | None,
    dynamic: Sequence[tuple[str, Path]],
    markerset: str = "lstm",
    config: StaticWindowConfig | None = None,
    count: int = 3,
) -> list[ScalingSource]:
    """Sources to scale on, best first. ``static``: the static trial's ``markers.trc`` (its
    stillest window, the only candidate); None: no static trial, and up to ``count`` of: the
    suitable frames of all the dynamic trials (``dynamic``: ``(trial name, markers.trc)``),
    those of each trial alone where there are several, then the stillest short windows, each
    seeing every marker the trial has (one NaN spoils a scaling pair), else 80% of them."""
    cfg = config or StaticWindowConfig()
    files = markerset_files(markerset)
    if static is not None:
        markers = read_trc(static)
        window = find_static_window(to_model_names(markers, files), cfg)
        return [ScalingSource(static.parent.name, "static", markers, window)]
    trials = [(name, read_trc(path)) for name, path in dynamic if path.is_file()]
    criteria = FrameCriteria(min_marker_fraction=cfg.min_marker_fraction)
    pairs = marker_pairs(files)
    whole = [whole_trial_source(trials, files, pairs, criteria)]
    if len(trials) > 1:
        whole += [whole_trial_source([t], files, pairs, criteria) for t in trials]
    found = []
    for name, markers in trials:
        named = to_model_names(markers, files)
        for fraction in (1.0, cfg.min_marker_fraction):
            try:
                windows = stillest_windows(
                    named, DYNAMIC_WINDOW_S, count, replace(cfg, min_marker_fraction=fraction)
                )
            except StaticTrialError:
                continue
            found += [ScalingSource(name, "dynamic", markers, w) for w in windows]
            break
    best = [w for w in whole if w is not None]
    if not best and not found:
        raise StaticTrialError(
            "the session has no static trial and no dynamic trial got as far as enhanced "
            "markers to scale on; add a static trial (2 s standing still)"
        )
    return (best + sorted(found, key=lambda s: s.window.motion_mm))[:count]


def marker_pairs(files: MarkerSetFiles) -> list[tuple[str, str]]:
    """The marker pairs of the marker set's scaling measurements."""
    pairs = []
    for pair in ET.parse(files.scaling_setup).getroot().iter("MarkerPair"):
        names = (pair.findtext("markers") or "").split()
        if len(names) == 2:
            pairs.append((names[0], names[1]))
    return pairs


def whole_trial_source(
    trials: Sequence[tuple[str, MarkerTrajectories]],
    files: MarkerSetFiles,
    pairs: Sequence[tuple[str, str]],
    criteria: FrameCriteria,
) -> ScalingSource | None:
    """The pseudo-static trial made of the suitable frames of ``trials`` (``(name, markers)``,
    which may differ in frame rate; the first's is used), aligned on the most upright of them;
    None when no frame sees the markers most frames see."""
    if not trials:
        return None
    names = tuple(n for n in trials[0][1].names if all(n in t.names for _, t in trials[1:]))
    trajs = {name: t.select(names) for name, t in trials}
    chosen = choose_level(
        [qualifying(n, t, criteria) for n, t in trajs.items()], criteria.min_frames
    )
    if not sum(c.indices.size for c in chosen):
        return None
    frames = np.concatenate([trajs[c.trial].positions[c.indices] for c in chosen])
    flexion = np.concatenate([c.flexion_deg for c in chosen])
    rate = trials[0][1].rate_hz
    pooled = MarkerTrajectories(names, frames, rate, np.arange(len(frames)) / rate)
    distances = pair_distances(to_model_names(pooled, files), pairs)
    keep = typical_frames(distances, criteria.trim_fraction, criteria.min_frames)
    if keep.size > criteria.max_frames:  # a long session: evenly spaced, for the ScaleTool
        keep = keep[np.linspace(0, keep.size - 1, criteria.max_frames).round().astype(int)]
    frames, flexion = frames[keep], flexion[keep]
    aligned = aligned_frames(list(frames), names, frames[int(np.argmin(flexion))])
    times = np.arange(len(aligned)) / rate
    window = StaticWindow(
        start=0,
        stop=len(aligned),
        start_s=0.0,
        end_s=float(times[-1]),
        threshold_mm=float("inf"),
        motion_mm=float("nan"),
        root="torso (frames aligned on it)",
    )
    used = [c.trial for c in chosen]
    return ScalingSource(
        ", ".join(used),
        "dynamic",
        MarkerTrajectories(names, aligned, rate, times),
        window,
        FrameSelection(chosen[0].level, sum(t.n_frames for n, t in trajs.items() if n in used)),
    )


@dataclass(frozen=True)
class ScaledOn:
    """The scaled model, the source it was scaled on, and why each better one was refused."""

    result: ScalingResult
    source: ScalingSource
    refused: tuple[str, ...]


def scale_on_sources(
    sources: Sequence[ScalingSource],
    height_m: float,
    mass_kg: float,
    out_dir: Path,
    markerset: str = "lstm",
    config: ScalingConfig | None = None,
) -> ScaledOn:
    """Scale on the first of ``sources`` (best first, from :func:`scaling_sources`) whose
    scaling holds: without a static trial the next stillest window may scale where the
    stillest did not. Raises ScalingError naming every refusal."""
    refused: list[str] = []
    for source in sources:
        window = (source.window.start_s, source.window.end_s)
        try:
            res = scale_model(source.markers, height_m, mass_kg, out_dir, markerset, window, config)
        except ScalingError as exc:
            refused.append(f"{source.trial} {window[0]:.2f}-{window[1]:.2f} s: {exc}")
            if source is sources[-1]:
                raise ScalingError("; ".join(refused)) from exc
        else:
            return ScaledOn(res, source, tuple(refused))
    raise StaticTrialError("no window to scale on; add a static trial (2 s standing still)")
