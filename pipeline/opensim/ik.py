"""OpenSim inverse kinematics, run in-process from the Pose2Sim setups, and the one place the
InverseKinematicsTool is set up (:func:`configure_ik_tool`, :func:`run_ik_tool`), for the
markerless trials here and the marker-based mocap of pipeline.opensim.mocap alike.

:func:`run_ik` loads the marker set's IK setup, fits its tasks to the markers the trial really
has (dropping and logging the rest), solves on a trimmed copy of the scaled model
(pipeline.opensim.model.trim_for_ik) from its default pose with the root body (pelvis) fitted
to the first frame's markers (pipeline.opensim.ik_seed), and writes to ``out_dir``:
``<name>.trc``, ``<name>.mot`` (degrees; every coordinate of the scaled model),
``<name>_marker_errors.sto`` (per frame: RMS and max distance in metres between experimental
and model markers, over the IK markers seen in that frame, and their count),
``<name>_ik_setup.xml`` and ``<name>_ik.log``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from pipeline.errors import InverseKinematicsError
from pipeline.io.atomic import write_text_atomic
from pipeline.io.mot import read_mot, write_mot
from pipeline.io.trc import write_trc
from pipeline.opensim.ik_seed import seed_root_pose
from pipeline.opensim.model import IKModelTrim, load_model, trim_for_ik
from pipeline.opensim.setup import (
    applied_marker_tasks,
    drop_absent_ik_tasks,
    marker_names,
    markerset_files,
    opensim_log,
    present_markers,
    read_marker_locations,
    to_model_names,
)
from pipeline.stage_configs import IKConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class IKResult:
    """``coordinates`` covers the solved frames (degrees/metres); ``marker_rms_m`` and
    ``marker_max_m`` are ``(T,)`` over those frames; ``skipped_frames`` index the input.
    ``unobserved`` coordinates (no marker moves with them: neck, wrists, mtp for the LSTM set)
    were pruned and hold their default values."""

    mot_path: Path
    marker_errors_path: Path
    coordinates: Coordinates
    marker_rms_m: np.ndarray
    marker_max_m: np.ndarray
    seconds: float
    skipped_frames: tuple[int, ...]
    dropped: tuple[str, ...]
    unobserved: tuple[str, ...]
    log_path: Path


def run_ik(
    model_path: Path | str,
    trial: MarkerTrajectories,
    out_dir: Path | str,
    markerset: str = "lstm",
    name: str = "trial",
    config: IKConfig | None = None,
) -> IKResult:
    """Inverse kinematics of ``trial`` (positions ``(T, M, 3)``, m) on the scaled model."""
    cfg = config or IKConfig()
    files = markerset_files(markerset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    trial = to_model_names(trial, files)
    log_path = out / f"{name}_ik.log"
    raw_mot = out / f"{name}.ik.tmp.mot"
    with opensim_log(log_path, cfg.opensim_log_level):
        model = load_model(model_path)
        all_coords = tuple(c.getName() for c in model.getCoordinateSet())
        model_markers = marker_names(model.getMarkerSet())
        tool = osim.InverseKinematicsTool(str(files.ik_setup))
        tasks = tool.getIKTaskSet()
        wanted = applied_marker_tasks(tasks)
        named = [m for m in wanted if m in model_markers and m in trial.names]
        if not named:
            raise InverseKinematicsError(
                f"none of the {markerset!r} IK markers ({', '.join(wanted)}) is in {name!r}; "
                "is it the right marker set?"
            )
        present = present_markers(trial)
        used = [m for m in named if m in present]
        if not used:
            raise InverseKinematicsError(f"{name!r} has no marker data: every sample is NaN")
        seen = np.isfinite(trial.select(used).positions).all(axis=2).sum(axis=1)
        keep = np.flatnonzero(seen >= cfg.min_markers_per_frame)
        skipped = tuple(int(i) for i in np.flatnonzero(seen < cfg.min_markers_per_frame))
        if keep.size == 0:
            raise InverseKinematicsError(
                f"no frame of {name!r} sees {cfg.min_markers_per_frame} of the {len(used)} IK "
                "markers; the trial is empty (all NaN)"
            )
        if skipped:
            log.warning(
                "%s: skipping %d frame(s) with no IK markers: %s", name, len(skipped), skipped
            )
        solved = MarkerTrajectories(
            trial.names, trial.positions[keep], trial.rate_hz, trial.times[keep]
        )
        trc = write_trc(out / f"{name}.trc", solved)
        trim = trim_for_ik(model, used, prune=cfg.trim_model, unclamp=cfg.unclamp)
        first = solved.select(used)
        seed_root_pose(model, first.names, first.positions[0])  # None: the default pose
        remaining = {c.getName() for c in model.getCoordinateSet()}
        dropped = drop_absent_ik_tasks(tasks, set(used), remaining, f"IK {name}")
        for task, weight in cfg.task_weights:
            if tasks.contains(task):
                tasks.get(task).setWeight(weight)
                tasks.get(task).setApply(tasks.get(task).getApply() and weight > 0)
        configure_ik_tool(tool, name, model, trc, solved.times, raw_mot, cfg.accuracy, model_path)
        tool.printToXML(str(out / f"{name}_ik_setup.xml"))
        run_ik_tool(tool, name, raw_mot, log_path)
    coords = full_coordinates(read_mot(raw_mot), all_coords, trim)
    raw_mot.unlink()
    mot_path = write_mot(out / f"{name}.mot", coords, name=name)
    locations = marker_locations_file(raw_mot, name)
    rms, peak, count = marker_errors(locations, solved.select(used))
    locations.unlink()
    errors_path = write_marker_errors(
        out / f"{name}_marker_errors.sto", coords.times, rms, peak, count
    )
    return IKResult(
        mot_path=mot_path,
        marker_errors_path=errors_path,
        coordinates=coords,
        marker_rms_m=rms,
        marker_max_m=peak,
        seconds=time.perf_counter() - start,
        skipped_frames=skipped,
        dropped=tuple(dropped),
        unobserved=tuple(n for n, _ in trim.removed_coordinates),
        log_path=log_path,
    )


def configure_ik_tool(
    tool: osim.InverseKinematicsTool,
    name: str,
    model: osim.Model,
    trc: Path,
    times: np.ndarray,
    motion: Path,
    accuracy: float,
    model_file: Path | str | None = None,
) -> osim.InverseKinematicsTool:
    """Point ``tool`` (its task set already fitted) at ``model`` and the frames ``times`` (s)
    of ``trc``; it writes ``motion`` and, next to it, the model's marker locations."""
    tool.setName(name)
    tool.setModel(model)
    if model_file is not None:
        tool.set_model_file(str(model_file))  # for the printed setup; the model is set above
    tool.set_marker_file(str(trc))
    # Padded: the .trc stores rounded times, and OpenSim drops frames outside the range.
    tool.set_time_range(0, float(times[0]) - 1e-6)
    tool.set_time_range(1, float(times[-1]) + 1e-6)
    tool.setResultsDir(str(motion.parent))
    tool.set_output_motion_file(str(motion))
    tool.set_accuracy(accuracy)
    tool.set_report_errors(False)
    tool.set_report_marker_locations(True)
    return tool


def run_ik_tool(tool: osim.InverseKinematicsTool, name: str, motion: Path, log_path: Path) -> None:
    """Run a tool from :func:`configure_ik_tool`; InverseKinematicsError if it fails."""
    try:
        ok = tool.run()
    except RuntimeError as exc:
        raise InverseKinematicsError(
            f"OpenSim IK failed on {name!r} ({exc}); details in {log_path}"
        ) from exc
    if not ok or not motion.is_file():
        raise InverseKinematicsError(f"OpenSim IK wrote no motion for {name!r}; see {log_path}")


def marker_locations_file(motion: Path, name: str) -> Path:
    """Where the tool of :func:`configure_ik_tool` named ``name`` put the model's markers."""
    return motion.parent / f"{name}_ik_model_marker_locations.sto"


def full_coordinates(raw: Coordinates, names: tuple[str, ...], trim: IKModelTrim) -> Coordinates:
    """Every coordinate of the scaled model, in its order; pruned ones at their defaults."""
    defaults = dict(trim.removed_coordinates)
    columns = []
    for n in names:
        if n in raw.names:
            columns.append(raw.column(n))
        else:
            columns.append(np.full(raw.times.shape, defaults.get(n, 0.0)))
    return Coordinates(names, np.stack(columns, axis=1), raw.times)


def marker_errors(
    locations_sto: Path, experimental: MarkerTrajectories
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame RMS, max (m) and count of model-vs-experimental distances over seen markers."""
    model = read_marker_locations(locations_sto, experimental.names)
    if model.shape != experimental.positions.shape:
        raise InverseKinematicsError(
            f"IK solved {model.shape[0]} frames but the trial has {experimental.n_frames}"
        )
    dist = np.linalg.norm(model - experimental.positions, axis=2)  # (T, M), NaN where unseen
    count = np.isfinite(dist).sum(axis=1)
    with np.errstate(invalid="ignore"):
        rms = np.sqrt(np.nanmean(dist**2, axis=1))
        peak = np.nanmax(dist, axis=1)
    return rms, peak, count


def write_marker_errors(
    path: Path, times: np.ndarray, rms: np.ndarray, peak: np.ndarray, count: np.ndarray
) -> Path:
    lines = [
        "IK marker errors (m)",
        "version=1",
        f"nRows={len(times)}",
        "nColumns=4",
        "inDegrees=no",
        "endheader",
        "time\tmarker_error_RMS\tmarker_error_max\tmarkers_seen",
    ]
    lines += [
        f"{t:.6f}\t{r:.8f}\t{m:.8f}\t{int(c)}"
        for t, r, m, c in zip(times, rms, peak, count, strict=True)
    ]
    return write_text_atomic(path, "\n".join(lines) + "\n")
