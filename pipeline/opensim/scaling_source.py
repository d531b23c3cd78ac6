"""Which frames the model is scaled on: the static trial's stillest window, or, in a session
with no static trial, the stillest window of its dynamic trials (as Pose2Sim scales on the
dynamic trial itself)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from pipeline.errors import StaticTrialError
from pipeline.io.trc import read_trc
from pipeline.opensim.setup import markerset_files, to_model_names
from pipeline.opensim.static_window import StaticWindow, find_static_window, stillest_windows
from pipeline.stage_configs import StaticWindowConfig
from pipeline.trajectories import MarkerTrajectories

#: Window taken from a dynamic trial: short, since a moving subject is still only briefly.
DYNAMIC_WINDOW_S = 0.2


@dataclass(frozen=True)
class ScalingSource:
    """The trial scaled on, its enhanced markers, and the window of them used."""

    trial: str
    kind: str
    markers: MarkerTrajectories
    window: StaticWindow

    def describe(self) -> dict[str, object]:
        w = self.window
        return {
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
    """Windows to scale on, best first. ``static``: the static trial's ``markers.trc`` (its
    stillest window, the only candidate); None: no static trial, and up to ``count`` of the
    stillest windows of the dynamic trials (``dynamic``: ``(trial name, markers.trc)``), each
    seeing every marker the trial has (one NaN spoils a scaling pair), else 80% of them."""
    cfg = config or StaticWindowConfig()
    files = markerset_files(markerset)
    if static is not None:
        markers = read_trc(static)
        window = find_static_window(to_model_names(markers, files), cfg)
        return [ScalingSource(static.parent.name, "static", markers, window)]
    found = []
    for name, path in dynamic:
        if not path.is_file():
            continue
        markers = read_trc(path)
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
    if not found:
        raise StaticTrialError(
            "the session has no static trial and no dynamic trial got as far as enhanced "
            "markers to scale on; add a static trial (2 s standing still)"
        )
    return sorted(found, key=lambda s: s.window.motion_mm)[:count]
