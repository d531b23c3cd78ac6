"""Scaling the generic OpenSim model to a subject, run in-process from the Pose2Sim setups.

:func:`scale_model` loads the marker set's scaling setup, fits its marker pairs and placer
tasks to the markers the static trial really has (dropping and logging the rest), sets every
file, time range and subject value through the OpenSim API, and runs the ScaleTool with its own
log file in ``out_dir``. Marker sets: ``"lstm"`` (the enhancer's 43 anatomical markers plus the
20 keypoints) and ``"body25"`` (the 20 keypoints).

Files written to ``out_dir``: ``static_<set>.trc``, ``scaled_<set>.osim``,
``scale_factors_<set>.xml``, ``scale_<set>_setup.xml``, ``scale_<set>.log``,
``generic_posed_<set>.osim`` (the generic model in the static pose) and the IK files
(pipeline.opensim.ik) of the mean static pose, ``static_pose_<set>*``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import opensim as osim

from pipeline.errors import PipelineError, ScalingError, StaticTrialError, SubjectError
from pipeline.io.trc import write_trc
from pipeline.opensim.ik import run_ik
from pipeline.opensim.model import (
    GENERIC_HEIGHT_M,
    load_model,
    set_default_pose,
    standing_height_m,
)
from pipeline.opensim.setup import (
    marker_names,
    markerset_files,
    opensim_log,
    read_scale_factors,
    run_scale_tool,
    to_model_names,
    visible_markers,
)
from pipeline.opensim.static_window import (
    StaticWindow,
    check_units,
    find_static_window,
)
from pipeline.stage_configs import ScalingConfig
from pipeline.subject_limits import HEIGHT_RANGE_M, MASS_RANGE_KG
from pipeline.trajectories import MarkerTrajectories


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
            with opensim_log(log_path, cfg.opensim_log_level, append=True):  # else on stdout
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
