"""The uncertainty step: after IK, how far each joint angle of the trial can be trusted.

The triangulation step keeps the views it triangulated (``triangulation_views.npz``). Here
they are re-solved (pipeline.uncertainty.resolves) with each camera left out and with their
2D keypoints resampled, through triangulation, filtering, enhancement and, on a subset of
frames, IK: all variants of a frame are solved one after another in one IK call, on the kept
pool. Their spread gives one stated interval per DOF (pipeline.uncertainty.intervals) and
the trial's trust flags (pipeline.uncertainty.flags), written to ``uncertainty.json`` and the
report.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import RunConfig
from pipeline.errors import PipelineError
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import read_mot
from pipeline.markers import ANATOMICAL_MARKERS, ROTATIONAL_DOFS
from pipeline.opensim.ik_chunks import run_ik_chunked
from pipeline.outputs import pose_layout, scaled_model_path, subject_height_m, trial_dir
from pipeline.session import Session, TrialSpec
from pipeline.trajectories import MarkerTrajectories
from pipeline.uncertainty.flags import (
    MIN_USED_FRACTION,
    camera_flags,
    dof_note,
    few_view_frames,
)
from pipeline.uncertainty.intervals import (
    intervals,
    rig_class,
    shipped_calibration,
    sigma_series,
    spread,
)
from pipeline.uncertainty.labels import pair_relabelling
from pipeline.uncertainty.resolves import (
    Variant,
    interleaved,
    reprojection_residuals,
    variant_markers,
    variants,
)
from pipeline.uncertainty.views_file import RESULT_FILE, VIEWS_FILE, load_views, view_cameras

#: IK solves at least this many frames per variant, whatever the budget.
MIN_FRAMES = 4


def _finite(values: dict[str, float]) -> dict[str, float | None]:
    return {k: (float(v) if np.isfinite(v) else None) for k, v in values.items()}


def _anatomical_ok(markers: MarkerTrajectories) -> np.ndarray:
    idx = [i for i, n in enumerate(markers.names) if n in ANATOMICAL_MARKERS]
    return np.isfinite(markers.positions[:, idx]).all(axis=(1, 2))


def _subset(ok: np.ndarray, n_variants: int, own_frames: int, budget: float) -> np.ndarray:
    """Frames spread evenly over those every variant can solve, as many as the budget buys."""
    usable = np.flatnonzero(ok)
    if usable.size == 0:
        raise PipelineError(
            "no frame has every anatomical marker in every re-solve; the trial's keypoints "
            "are too sparse to state an uncertainty (set uncertainty.mode to 'off')"
        )
    n = max(MIN_FRAMES, int(budget * own_frames / n_variants))
    n = min(n, usable.size)
    return usable[np.unique(np.linspace(0, usable.size - 1, n).round().astype(int))]


def _solve(
    model: Path, per_variant: list[MarkerTrajectories], frames: np.ndarray, work: Path, config
) -> tuple[np.ndarray, tuple[str, ...], float]:
    """``(V, F, D)`` joint angles of every variant on ``frames``, the DOFs, IK seconds."""
    combined = interleaved(per_variant, frames)
    shutil.rmtree(work, ignore_errors=True)
    ik = run_ik_chunked(
        model,
        combined,
        work,
        name="uncertainty",
        config=config.ik,
        workers=config.ik_workers,
    ).result
    shutil.rmtree(work, ignore_errors=True)
    coords = ik.coordinates
    dofs = tuple(d for d in ROTATIONAL_DOFS if d in coords.names and d not in ik.unobserved)
    rows = np.rint(coords.times * combined.rate_hz).astype(int)
    angles = np.full((combined.n_frames, len(dofs)), np.nan)
    angles[rows] = coords.values[:, [coords.names.index(d) for d in dofs]]
    V = len(per_variant)
    return angles.reshape(len(frames), V, len(dofs)).transpose(1, 0, 2), dofs, ik.seconds


def step_uncertainty(
    session: Session, trial: TrialSpec, out: Path, config: RunConfig, model: Path | None = None
) -> dict[str, Any]:
    """``triangulation_views.npz`` + the scaled model -> ``uncertainty.json``."""
    cfg = config.uncertainty
    tdir = trial_dir(out, trial)
    if cfg.mode == "off":
        result: dict[str, Any] = {"mode": "off"}
        write_json_atomic(tdir / RESULT_FILE, result)
        return result
    start = time.perf_counter()
    views, names, fps, threshold = load_views(tdir / VIEWS_FILE)
    cams = view_cameras(tdir / VIEWS_FILE, session.cameras, names)  # as triangulated
    min_conf = config.triangulation.min_confidence
    fit = reprojection_residuals(views, cams, min_conf, threshold)
    residual_px = dict(zip(names, fit.median_px().tolist(), strict=True))
    used = dict(zip(names, fit.used_fraction().tolist(), strict=True))
    # A camera whose views the triangulation mostly rejected took no part in the result:
    # re-solving without it would measure nothing, and with it a left-out other camera would
    # leave its disagreeing views to decide. It is flagged, and the re-solves use the rest.
    active = [i for i, n in enumerate(names) if used[n] >= MIN_USED_FRACTION]
    if len(active) < 2:
        active = list(range(len(names)))
    dropped = "+".join(n for i, n in enumerate(names) if i not in active)
    every = Variant(f"with:{dropped}", tuple(range(len(names))), views)
    every_cams = cams
    if len(active) < len(names):
        views, cams = views[active], [cams[i] for i in active]
        fit = reprojection_residuals(views, cams, min_conf, threshold)
    # A pair's labels that jump in time could be either way round: re-solved the other way.
    relabel = {}
    if len(cams) == 2:
        diagonal = max(float(np.hypot(*c.image_size)) for c in cams)
        relabel = pair_relabelling(views, min_conf, fps, diagonal)
    plan = variants(views, cams, fit, cfg.samples, cfg.seed, relabel)
    height_m = subject_height_m(out, session.subject.height_m)
    layout = pose_layout(out, trial, names)  # the run's, from all its cameras
    body = (height_m, session.subject.mass_kg)
    per_variant = [variant_markers(v, cams, fps, threshold, config, body, layout) for v in plan]
    labels = [v.label for v in plan]
    if len(active) < len(names):
        # ...but the run's result took the views of it that agreed: how far they moved it is
        # an answer the re-solves must count (a camera 3 deg off left some that mattered).
        labels.append(every.label)
        per_variant.append(variant_markers(every, every_cams, fps, threshold, config, body, layout))
    ok = np.logical_and.reduce([_anatomical_ok(m) for m in per_variant])
    own_frames = read_mot(tdir / "kinematics.mot").values.shape[0]
    frames = _subset(ok, len(per_variant), own_frames, cfg.ik_budget)
    resolve_s = time.perf_counter() - start
    angles, dofs, ik_s = _solve(
        model or scaled_model_path(out), per_variant, frames, tdir / "uncertainty_ik", config
    )
    calibration = shipped_calibration()
    s = spread(labels, angles, dofs)
    per_dof = intervals(s, calibration, len(cams))
    poor = [d for d, v in per_dof.items() if v["sigma_deg"] > cfg.poorly_observed_deg]
    for d in per_dof:
        per_dof[d]["poorly_observed"] = d in poor
    few_runs, few_flag = few_view_frames(views, min_conf, fps)
    flags = camera_flags(names, s.camera_effect_deg, residual_px, used)
    flags += [few_flag] if few_flag is not None else []
    result = {
        "mode": cfg.mode,
        "cameras": len(names),
        "cameras_re_solved": [names[i] for i in active],
        "variants": labels,
        "frames_solved": int(len(frames)),
        "ik_frames": int(len(frames) * len(per_variant)),
        "ik_frames_of_trial": int(own_frames),
        "seconds_resolve": resolve_s,
        "seconds_ik": ik_s,
        "dofs": per_dof,
        "series": {
            "frames": frames.tolist(),
            "times_s": [round(float(f) / fps, 4) for f in frames],
            "sigma_deg": sigma_series(s, calibration, len(cams)),
        },
        "camera_effect_deg": s.camera_effect_deg,
        "camera_residual_px": _finite(residual_px),
        "camera_used_fraction": _finite(used),
        "few_view_stretches": few_runs,
        "relabelled_stretches": {cams[c].name: runs for c, runs in relabel.items()},
        # The trial's flags (a camera, frames short of views); a wide DOF is no fault of the
        # trial's, and is named apart.
        "flags": flags,
        "flagged": bool(flags),
        "poorly_observed": poor,
        "poorly_observed_note": dof_note(poor, cfg.poorly_observed_deg),
        "calibration": calibration.version,
        "calibration_class": rig_class(len(cams)),
    }
    write_json_atomic(tdir / RESULT_FILE, result)
    return result
