"""The two array containers every stage passes around: marker trajectories and coordinates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputShapeError


@dataclass(frozen=True)
class MarkerTrajectories:
    """3D marker (or keypoint) positions over time.

    positions: ``(T, M, 3)`` in metres, world frame Y up; NaN marks a missing sample.
    times: ``(T,)`` seconds.
    """

    names: tuple[str, ...]
    positions: np.ndarray
    rate_hz: float
    times: np.ndarray

    def __post_init__(self) -> None:
        p = self.positions
        if p.ndim != 3 or p.shape[2] != 3:
            raise InputShapeError(f"marker positions must be (T, M, 3), got {p.shape}")
        if p.shape[1] != len(self.names):
            raise InputShapeError(f"{p.shape[1]} marker columns but {len(self.names)} names")
        if self.times.shape != (p.shape[0],):
            raise InputShapeError(f"times must be ({p.shape[0]},), got {self.times.shape}")
        if not self.rate_hz > 0:
            raise InputShapeError(f"rate_hz must be positive, got {self.rate_hz}")

    @classmethod
    def from_array(
        cls,
        names: tuple[str, ...] | list[str],
        positions: np.ndarray,
        rate_hz: float,
        start_s: float = 0.0,
    ) -> MarkerTrajectories:
        t = start_s + np.arange(positions.shape[0]) / rate_hz
        return cls(tuple(names), np.asarray(positions, dtype=float), float(rate_hz), t)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    def marker(self, name: str) -> np.ndarray:
        """``(T, 3)`` trajectory of one marker."""
        try:
            return self.positions[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no marker {name!r}; have {', '.join(self.names)}") from None

    def select(self, names: tuple[str, ...] | list[str]) -> MarkerTrajectories:
        idx = [self.names.index(n) for n in names]
        return MarkerTrajectories(tuple(names), self.positions[:, idx], self.rate_hz, self.times)

    def merged(self, other: MarkerTrajectories) -> MarkerTrajectories:
        """This set plus ``other``'s markers that are not already here (same frames)."""
        if other.n_frames != self.n_frames:
            raise InputShapeError(f"cannot merge {other.n_frames} frames into {self.n_frames}")
        extra = [n for n in other.names if n not in self.names]
        pos = np.concatenate([self.positions, other.select(extra).positions], axis=1)
        return MarkerTrajectories(self.names + tuple(extra), pos, self.rate_hz, self.times)

    def frames(self, start: int, stop: int) -> MarkerTrajectories:
        return MarkerTrajectories(
            self.names, self.positions[start:stop], self.rate_hz, self.times[start:stop]
        )


@dataclass(frozen=True)
class Coordinates:
    """Generalized coordinates over time, as in an OpenSim .mot.

    values: ``(T, C)``; rotational coordinates in degrees, translations in metres.
    """

    names: tuple[str, ...]
    values: np.ndarray
    times: np.ndarray

    def __post_init__(self) -> None:
        v = self.values
        if v.ndim != 2 or v.shape[1] != len(self.names):
            raise InputShapeError(
                f"coordinate values must be (T, {len(self.names)}), got {v.shape}"
            )
        if self.times.shape != (v.shape[0],):
            raise InputShapeError(f"times must be ({v.shape[0]},), got {self.times.shape}")

    def column(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no coordinate {name!r}") from None
