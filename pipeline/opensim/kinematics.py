"""OpenSim scaling and inverse kinematics, run in-process from the Pose2Sim setups.

Both stages load a setup XML, fit its tasks to the markers the trial really has (dropping and
logging the rest), set every file, time range and subject value through the OpenSim API, and
run the tool with its own log file in ``out_dir``. Marker sets: ``"lstm"`` (the enhancer's 43
anatomical markers plus the 20 keypoints) and ``"body25"`` (the 20 keypoints).

Files written to ``out_dir``. Scaling: ``static_<set>.trc``, ``scaled_<set>.osim``,
``scale_factors_<set>.xml``, ``scale_<set>_setup.xml``, ``scale_<set>.log``,
``generic_posed_<set>.osim`` (the generic model in the static pose) and the IK files of the
mean static pose, ``static_pose_<set>*``. Each IK trial: ``<name>.trc``, ``<name>.mot``
(degrees; every coordinate of the scaled model), ``<name>_marker_errors.sto`` (per frame: RMS
and max distance in metres between experimental and model markers, over the IK markers seen in
that frame, and their count), ``<name>_ik_setup.xml`` and ``<name>_ik.log``.
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from pipeline.errors import (
    InverseKinematicsError,
    PipelineError,
    ScalingError,
    StaticTrialError,
    SubjectError,
)
from pipeline.io.atomic import write_text_atomic
from pipeline.io.mot import read_mot, write_mot
from pipeline.io.trc import write_trc
from pipeline.opensim.setup import (
    IKModelTrim,
    applied_marker_tasks,
    drop_absent_ik_tasks,
    load_model,
    marker_names,
    markerset_files,
    opensim_log,
    present_markers,
    read_marker_locations,
    read_scale_factors,
    run_scale_tool,
    set_default_pose,
    standing_height_m,
    to_model_names,
    trim_for_ik,
    visible_markers,
)
from pipeline.opensim.static_window import StaticWindow, check_units, find_static_window
from pipeline.stage_configs import IKConfig, ScalingConfig
from pipeline.trajectories import Coordinates, MarkerTrajectories

log = logging.getLogger(__name__)

HEIGHT_RANGE_M = (0.5, 2.5)
#: The generic model is the Rajagopal / Lai-Uhlrich adult of 1.70 m and 75 kg; its eyes sit at
#: 1.58 m, 0.93 of that, as anthropometric tables have it.
GENERIC_HEIGHT_M = 1.70
MASS_RANGE_KG = (10.0, 300.0)


@dataclass(frozen=True)
class ScalingResult:
    """``scale_factors``: body -> (sx, sy, sz). Marker errors are from IK on the mean static
    pose (None when ``static_pose_ik`` is off)."""

    model_path: Path
    markerset: str
    scale_factors: Mapping[str, tuple[float, float, float]]
    time_range_s: tuple[float, float]
    implied_height_m: float
    marker_rms_m: float | None
    marker_max_m: float | None
    seconds: float
    dropped: tuple[str, ...]
    log_path: Path
    static_window: StaticWindow | None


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


def scale_model(
    static: MarkerTrajectories,
    height_m: float,
    mass_kg: float,
    out_dir: Path | str,
    markerset: str = "lstm",
    time_range: tuple[float, float] | None = None,
    config: ScalingConfig | None = None,
) -> ScalingResult:
    """Scale the generic model to the subject of ``static`` (positions ``(T, M, 3)``, m) over
    its stillest window (or ``time_range``, seconds); write and return the scaled model.

    The setups scale from marker-pair distances, several across a joint (shoulder-elbow,
    knee-ankle, hip centre-knee), measured on the model in its default pose, which has the
    arms out in a T. With ``match_static_pose`` the generic model is first posed like the
    subject (IK of the mean static pose on a first scaling) and scaled again; without it an
    arms-down static trial over-scales the humeri by ~10%.
    """
    cfg = config or ScalingConfig()
    check_subject(height_m, mass_kg)
    check_units(static)
    files = markerset_files(markerset)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    static = to_model_names(static, files)
    window = None
    if time_range is None:
        window = find_static_window(static, cfg.static_window)
        time_range = (window.start_s, window.end_s)
    in_range = np.flatnonzero(
        (static.times >= time_range[0] - 1e-9) & (static.times <= time_range[1] + 1e-9)
    )
    if in_range.size == 0:
        raise StaticTrialError(
            f"time range {time_range[0]:.2f}-{time_range[1]:.2f} s holds no frame of the static "
            f"trial ({static.times[0]:.2f}-{static.times[-1]:.2f} s)"
        )
    still = static.frames(int(in_range[0]), int(in_range[-1]) + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # markers never seen stay NaN
        mean = np.nanmean(still.positions, axis=0, keepdims=True)
    mean_pose = MarkerTrajectories(still.names, mean, still.rate_hz, still.times[:1])
    trc = write_trc(out / f"static_{markerset}.trc", static)
    model_path = out / f"scaled_{markerset}.osim"
    tmp_model = out / f"scaled_{markerset}.tmp.osim"
    outputs = (
        tmp_model,
        out / f"scale_factors_{markerset}.xml",
        out / f"scale_{markerset}_setup.xml",
    )
    log_path = out / f"scale_{markerset}.log"
    pose_name = f"static_pose_{markerset}"
    subject = (height_m, mass_kg)

    def scale(generic: Path, append: bool) -> tuple[list[str], dict, float]:
        with opensim_log(log_path, cfg.opensim_log_level, append=append):
            original = load_model(files.model)
            # ModelScaler averages every frame of the window, so one NaN spoils a pair
            available = visible_markers(still) & marker_names(osim.MarkerSet(str(files.markers)))
            try:
                dropped = run_scale_tool(
                    files, generic, trc, time_range, subject, available, outputs
                )
            except ScalingError as exc:
                raise ScalingError(f"{exc}; details in {log_path}") from exc
            scaled = load_model(tmp_model)
            if generic != files.model:  # back to the generic default pose
                set_default_pose(scaled, original).printToXML(str(tmp_model))
            factors = read_scale_factors(outputs[1], original)
            return dropped, factors, standing_height_m(scaled, original, GENERIC_HEIGHT_M)

    try:
        dropped, factors, implied = scale(files.model, append=False)
        check_scale_factors(factors, height_m, implied, cfg)
        if cfg.match_static_pose:
            pose = run_ik(tmp_model, mean_pose, out, markerset, name=pose_name).coordinates
            posed = out / f"generic_posed_{markerset}.osim"
            set_default_pose(load_model(files.model), pose).printToXML(str(posed))
            dropped, factors, implied = scale(posed, append=True)
            check_scale_factors(factors, height_m, implied, cfg)
    except PipelineError:
        tmp_model.unlink(missing_ok=True)
        raise
    tmp_model.replace(model_path)
    rms = peak = None
    if cfg.static_pose_ik:
        pose_ik = run_ik(model_path, mean_pose, out, markerset, name=pose_name)
        rms, peak = float(pose_ik.marker_rms_m[0]), float(pose_ik.marker_max_m[0])
    return ScalingResult(
        model_path=model_path,
        markerset=markerset,
        scale_factors=factors,
        time_range_s=(float(time_range[0]), float(time_range[1])),
        implied_height_m=implied,
        marker_rms_m=rms,
        marker_max_m=peak,
        seconds=time.perf_counter() - start,
        dropped=tuple(dropped),
        log_path=log_path,
        static_window=window,
    )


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
        remaining = {c.getName() for c in model.getCoordinateSet()}
        dropped = drop_absent_ik_tasks(tasks, set(used), remaining, f"IK {name}")
        for task, weight in cfg.task_weights:
            if tasks.contains(task):
                tasks.get(task).setWeight(weight)
                tasks.get(task).setApply(tasks.get(task).getApply() and weight > 0)
        tool.setName(name)
        tool.setModel(model)
        tool.set_model_file(str(model_path))
        tool.set_marker_file(str(trc))
        # Padded: the .trc stores rounded times, and OpenSim drops frames outside the range.
        tool.set_time_range(0, float(solved.times[0]) - 1e-6)
        tool.set_time_range(1, float(solved.times[-1]) + 1e-6)
        tool.setResultsDir(str(out))
        tool.set_output_motion_file(str(raw_mot))
        tool.set_accuracy(cfg.accuracy)
        tool.set_report_errors(False)
        tool.set_report_marker_locations(True)
        tool.printToXML(str(out / f"{name}_ik_setup.xml"))
        try:
            ok = tool.run()
        except RuntimeError as exc:
            raise InverseKinematicsError(
                f"OpenSim IK failed on {name!r} ({exc}); details in {log_path}"
            ) from exc
        if not ok or not raw_mot.is_file():
            raise InverseKinematicsError(f"OpenSim IK wrote no motion for {name!r}; see {log_path}")
    coords = _full_coordinates(read_mot(raw_mot), all_coords, trim)
    raw_mot.unlink()
    mot_path = write_mot(out / f"{name}.mot", coords, name=name)
    locations = out / f"{name}_ik_model_marker_locations.sto"
    rms, peak, count = _marker_errors(locations, solved.select(used))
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


def check_subject(height_m: float, mass_kg: float) -> None:
    lo, hi = HEIGHT_RANGE_M
    if not lo <= height_m <= hi:
        raise SubjectError(
            f"height {height_m:g} m is outside {lo}-{hi} m; give the height in metres (e.g. 1.75)"
        )
    lo, hi = MASS_RANGE_KG
    if not lo <= mass_kg <= hi:
        raise SubjectError(f"mass {mass_kg:g} kg is outside {lo:g}-{hi:g} kg; give it in kg")


def check_scale_factors(
    factors: Mapping[str, tuple[float, float, float]],
    height_m: float,
    implied_height_m: float,
    cfg: ScalingConfig,
) -> None:
    """Raise ScalingError naming the segments whose factors are anthropometrically absurd."""
    lo, hi = cfg.min_factor, cfg.max_factor
    bad = {b: f for b, f in factors.items() if min(f) < lo or max(f) > hi}
    if bad:
        typical = float(np.median([v for f in factors.values() for v in f]))
        raise ScalingError(
            f"implausible scale factors (allowed {lo:g}-{hi:g}) for {_listing(bad)}; "
            f"{_likely_cause(typical, len(bad), len(factors))}"
        )
    uneven = []
    for body, right in factors.items():
        left = factors.get(body[:-2] + "_l") if body.endswith("_r") else None
        if left is None:
            continue
        gap = max(abs(r - q) / ((r + q) / 2) for r, q in zip(right, left, strict=True))
        if gap > cfg.max_left_right_mismatch:
            uneven.append(f"{body[:-2]} (right {_fmt(right)}, left {_fmt(left)})")
    if uneven:
        raise ScalingError(
            f"left and right differ by more than {cfg.max_left_right_mismatch:.0%} for "
            f"{', '.join(uneven)}; left/right markers may be swapped, or one limb mistracked"
        )
    off = abs(implied_height_m - height_m) / height_m
    if off > cfg.max_height_mismatch:
        raise ScalingError(
            f"the scaled model stands {implied_height_m:.2f} m tall but the subject's height is "
            f"{height_m:.2f} m ({off:.0%} off, over {cfg.max_height_mismatch:.0%}); check the "
            "height entered (in metres) and that the static trial shows this subject"
        )


def _likely_cause(typical: float, n_bad: int, n_all: int) -> str:
    if typical > 100:
        return "markers look 1000x too big: millimetres read as metres? check the TRC's Units"
    if typical < 0.01:
        return "markers look 1000x too small: metres read as millimetres? check the TRC's Units"
    if n_bad > n_all / 2:
        return (
            f"most segments are {typical:.2f}x the generic {GENERIC_HEIGHT_M} m model: wrong units "
            "(cm?), a camera calibration at the wrong scale, or the wrong height/subject"
        )
    return "only these segments are off: their markers are likely mistracked or swapped"


def _fmt(f: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in f) + ")"


def _listing(bad: Mapping[str, tuple[float, float, float]], most: int = 6) -> str:
    items = [f"{b} {_fmt(f)}" for b, f in list(bad.items())[:most]]
    more = f" and {len(bad) - most} more" if len(bad) > most else ""
    return ", ".join(items) + more


def _full_coordinates(raw: Coordinates, names: tuple[str, ...], trim: IKModelTrim) -> Coordinates:
    """Every coordinate of the scaled model, in its order; pruned ones at their defaults."""
    defaults = dict(trim.removed_coordinates)
    columns = []
    for n in names:
        if n in raw.names:
            columns.append(raw.column(n))
        else:
            columns.append(np.full(raw.times.shape, defaults.get(n, 0.0)))
    return Coordinates(names, np.stack(columns, axis=1), raw.times)


def _marker_errors(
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
