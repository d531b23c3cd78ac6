"""OpenSim plumbing for scaling and IK: which asset files a marker set uses, fitting a setup's
tasks to the markers a trial really has, running the ScaleTool, reading the tools' outputs,
and a per-call log file. The model itself (loading, trimming, poses) is pipeline.opensim.model.

Everything that touches OpenSim's process-global logger runs under one lock (see
:func:`opensim_log`), so concurrent threads serialize their OpenSim calls.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from models.registry import load_registry
from pipeline.errors import MarkerSetError, ScalingError
from pipeline.model_assets import registry_errors
from pipeline.opensim.markersets import MARKERSET_FILES as _MARKERSETS
from pipeline.opensim.markersets import MARKERSETS
from pipeline.opensim.model import MODEL_FILE, MODEL_NAME, load_model
from pipeline.trajectories import MarkerTrajectories

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MarkerSetFiles:
    """The asset files of one marker set. ``renames`` maps our marker names to the model's."""

    name: str
    model: Path
    markers: Path
    scaling_setup: Path
    ik_setup: Path
    renames: tuple[tuple[str, str], ...] = ()


@registry_errors()
def markerset_files(name: str) -> MarkerSetFiles:
    """Locate a marker set's files through the model registry (raises if not installed)."""
    if name not in _MARKERSETS:
        raise MarkerSetError(f"unknown marker set {name!r}; use one of {', '.join(MARKERSETS)}")
    markers, scaling, ik, renames = _MARKERSETS[name]
    entry = load_registry().get(MODEL_NAME)
    return MarkerSetFiles(
        name=name,
        model=entry.file(MODEL_FILE),
        markers=entry.file(markers),
        scaling_setup=entry.file(scaling),
        ik_setup=entry.file(ik),
        renames=renames,
    )


def to_model_names(traj: MarkerTrajectories, files: MarkerSetFiles) -> MarkerTrajectories:
    """``traj`` with markers renamed to the marker set's names (e.g. midHip -> CHip)."""
    table = dict(files.renames)
    names = tuple(table.get(n, n) for n in traj.names)
    return MarkerTrajectories(names, traj.positions, traj.rate_hz, traj.times)


def present_markers(traj: MarkerTrajectories) -> set[str]:
    """Names of markers with at least one finite sample."""
    seen = np.isfinite(traj.positions).all(axis=2).any(axis=0)
    return {n for n, ok in zip(traj.names, seen, strict=True) if ok}


def visible_markers(traj: MarkerTrajectories) -> set[str]:
    """Names of markers finite in every frame."""
    seen = np.isfinite(traj.positions).all(axis=(0, 2))
    return {n for n, ok in zip(traj.names, seen, strict=True) if ok}


def marker_names(markers: osim.MarkerSet) -> set[str]:
    return {markers.get(i).getName() for i in range(markers.getSize())}


# --- logging ---------------------------------------------------------------------------

_LOCK = threading.RLock()


@contextmanager
def opensim_log(path: Path, level: str = "info", append: bool = False) -> Iterator[Path]:
    """Send OpenSim's log to ``path`` (a file sink added, then removed) while keeping its
    console output off stdout: OpenSim's console sink and raw ``std::cout`` prints (e.g.
    ``printBasicInfo``) cannot be detached, so file descriptor 1 points at /dev/null meanwhile.
    The logger and fd 1 are process-wide, hence the lock; contexts must not nest."""
    with _LOCK, _stdout_silenced():
        path.parent.mkdir(parents=True, exist_ok=True)
        if not append or not path.exists():
            path.write_text("")  # addFileSink wants a file it can open
        previous = osim.Logger.getLevelString()
        # OpenSim opens ./opensim.log on its first message; a second file sink is refused.
        osim.Logger.removeFileSink()
        osim.Logger.addFileSink(str(path))
        osim.Logger.setLevelString(level)
        cwd = os.getcwd()  # the tools chdir to their setup's folder and may not come back
        try:
            yield path
        finally:
            os.chdir(cwd)
            osim.Logger.setLevelString(previous)
            osim.Logger.removeFileSink()


@contextmanager
def _stdout_silenced() -> Iterator[None]:
    sys.stdout.flush()
    _flush_c_streams()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _flush_c_streams()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _flush_c_streams() -> None:
    ctypes.CDLL(None).fflush(None)


# --- setups ----------------------------------------------------------------------------


def drop_absent_ik_tasks(
    tasks: osim.IKTaskSet, markers: set[str], coordinates: set[str], what: str
) -> list[str]:
    """Disable every applied task whose marker (or coordinate) is not in ``markers`` (or
    ``coordinates``); log and return what was dropped."""
    dropped = []
    for i in range(tasks.getSize()):
        task = tasks.get(i)
        if not task.getApply():
            continue
        is_marker = task.getConcreteClassName() == "IKMarkerTask"
        if task.getName() not in (markers if is_marker else coordinates):
            task.setApply(False)
            dropped.append(("marker " if is_marker else "coordinate ") + task.getName())
    if dropped:
        log.info("%s: dropped %d task(s) with no data: %s", what, len(dropped), ", ".join(dropped))
    return dropped


def applied_marker_tasks(tasks: osim.IKTaskSet) -> list[str]:
    return [
        tasks.get(i).getName()
        for i in range(tasks.getSize())
        if tasks.get(i).getApply() and tasks.get(i).getConcreteClassName() == "IKMarkerTask"
    ]


def drop_absent_marker_pairs(measurements: osim.MeasurementSet, markers: set[str]) -> list[str]:
    """Remove marker pairs that use a marker not in ``markers``; raise ScalingError naming any
    applied measurement left without a pair. Returns the dropped pairs, e.g. ``"foot: a-b"``."""
    dropped = []
    for i in range(measurements.getSize()):
        m = measurements.get(i)
        if not m.getApply():
            continue
        pairs = m.getMarkerPairSet()
        every = []
        for k in reversed(range(pairs.getSize())):
            a, b = pairs.get(k).getMarkerName(0), pairs.get(k).getMarkerName(1)
            every.append(f"{a}+{b}")
            if a not in markers or b not in markers:
                dropped.append(f"{m.getName()}: {a}-{b}")
                pairs.remove(k)
        if pairs.getSize() == 0:
            lacking = sorted({n for p in every for n in p.split("+")} - markers)
            raise ScalingError(
                f"scaling measurement {m.getName()!r} has no usable marker pair (it needs one "
                f"of {', '.join(reversed(every))}); the static trial lacks "
                f"{', '.join(lacking)}: export those markers or use another marker set"
            )
    if dropped:
        log.info("scaling: dropped %d marker pair(s) with no data: %s", len(dropped), dropped)
    return dropped


def run_scale_tool(
    files: MarkerSetFiles,
    generic: Path,
    trc: Path,
    time_range: tuple[float, float],
    subject: tuple[float, float],
    available: set[str],
    outputs: tuple[Path, Path, Path],
) -> list[str]:
    """Run ``files.scaling_setup`` on ``generic`` with the static ``trc`` over ``time_range``
    (s) for ``subject`` = (height m, mass kg), dropping marker pairs and placer tasks outside
    ``available``; writes ``outputs`` = (model, scale factors, setup copy). Returns the drops."""
    out_model, out_factors, setup_copy = outputs
    span = osim.ArrayDouble(time_range[0], 0)
    span.insert(1, time_range[1])
    tool = osim.ScaleTool(str(files.scaling_setup))
    tool.setName(out_model.stem)
    tool.setPathToSubject("")  # it is prefixed to every file name, even absolute ones
    tool.setSubjectHeight(subject[0] * 1000.0)  # in mm; informational only
    tool.setSubjectMass(subject[1])
    tool.getGenericModelMaker().setModelFileName(str(generic))
    tool.getGenericModelMaker().setMarkerSetFileName(str(files.markers))
    scaler = tool.getModelScaler()
    dropped = drop_absent_marker_pairs(scaler.getMeasurementSet(), available)
    scaler.setMarkerFileName(str(trc))
    scaler.setTimeRange(span)
    scaler.setPreserveMassDist(True)
    scaler.setOutputModelFileName(str(out_model))
    scaler.setOutputScaleFileName(str(out_factors))
    placer = tool.getMarkerPlacer()
    model = load_model(generic)  # kept alive: iterating a dead model's set crashes
    coords = {c.getName() for c in model.getCoordinateSet()}
    dropped += drop_absent_ik_tasks(placer.getIKTaskSet(), available, coords, "marker placer")
    placer.setMarkerFileName(str(trc))
    placer.setTimeRange(span)
    placer.setOutputModelFileName(str(out_model))
    tool.printToXML(str(setup_copy))
    out_model.unlink(missing_ok=True)
    out_factors.unlink(missing_ok=True)
    try:
        tool.run()  # false whenever the marker placer is off, so judge by the files
    except RuntimeError as exc:
        raise ScalingError(f"OpenSim scaling failed: {exc}") from exc
    if not out_model.is_file() or not out_factors.is_file():
        raise ScalingError("OpenSim scaling wrote no model")
    return dropped


# --- tool outputs ----------------------------------------------------------------------


def read_scale_factors(path: Path, model: osim.Model) -> dict[str, tuple[float, float, float]]:
    """Body -> (sx, sy, sz) from a ScaleTool scale file, for the bodies of ``model``."""
    scales = osim.ScaleSet(str(path))
    bodies = {b.getName() for b in model.getBodySet()}
    out = {}
    for i in range(scales.getSize()):
        name, f = scales.get(i).getSegmentName(), scales.get(i).getScaleFactors()
        if name in bodies:
            out[name] = (float(f[0]), float(f[1]), float(f[2]))
    return out


def read_marker_locations(path: Path, names: Iterable[str]) -> np.ndarray:
    """``(T, M, 3)`` model marker positions from IK's ``_ik_model_marker_locations.sto``."""
    lines = path.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    labels = lines[end + 1].split("\t")
    data = np.loadtxt(lines[end + 2 :], ndmin=2)
    return np.stack([data[:, [labels.index(f"{m}_t{a}") for a in "xyz"]] for m in names], axis=1)
