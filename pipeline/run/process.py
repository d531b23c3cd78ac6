"""Process a session: pose -> sync -> triangulation -> filtering -> enhancement -> scaling -> IK.

Each step is a function of the session and a trial's output directory: it reads what earlier
steps wrote there and writes its own files under fixed names, atomically. So steps can run
in one process (``process_session``) or as separate queued tasks, and a rerun starts from
the step that failed. Where the files live is `pipeline.outputs`; which steps a trial runs,
in which order, is the table in `pipeline.run.steps`; the pose step is `pipeline.run.pose_step`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.calibration.refine import REFINED_CALIBRATION, refine_if_asked
from pipeline.camera import save_cameras
from pipeline.config import RunConfig, select_cameras
from pipeline.enhancement.enhancer import enhance
from pipeline.errors import PipelineError
from pipeline.filtering.butterworth import filter_trajectories
from pipeline.io.atomic import write_json_atomic
from pipeline.io.c3d import write_c3d
from pipeline.io.trc import read_trc, write_trc
from pipeline.markers import ANATOMICAL_MARKERS, KEYPOINTS
from pipeline.opensim.body_transforms import BODIES_FILE, body_transforms, write_body_transforms
from pipeline.opensim.ik_chunks import run_ik_chunked
from pipeline.opensim.scaling_source import scale_on_sources, scaling_sources
from pipeline.outputs import (
    height_path,
    model_dir,
    pose_layout,
    scaled_model_path,
    subject_height_m,
    trial_dir,
)
from pipeline.parallel import process_pool, warm_up
from pipeline.pose.keypoint_files import read_keypoints_npz
from pipeline.report import report_versions, trial_report
from pipeline.run.steps import Plan, Step, StepInputs, plan, role, split_at_session, steps_for
from pipeline.session import Session, TrialSpec
from pipeline.subject_height import session_height
from pipeline.sync.calibrated import sync_report, synchronize_calibrated
from pipeline.sync.velocity import trim_to_common_span
from pipeline.trajectories import MarkerTrajectories
from pipeline.triangulation.subject_selection import apply_selection, select_across_cameras
from pipeline.triangulation.view_agreement import triangulate_trial
from pipeline.uncertainty.views_file import VIEWS_FILE, save_views

#: Versions of the algorithms, stored with every result (bump on any change of output).
ALGORITHMS = {
    "sync": "lag-search-2",
    "triangulation": "weighted-dlt-2",  # adaptive threshold, flagged not dropped, L/R fix
    "calibration_refinement": "extrinsics-ba-1",  # robust BA, reference + baseline fixed
    "filtering": "butterworth-zero-phase-1",
    "process": "process-2",  # scaling without a static trial, or on a short one
    "ik": "opensim-ik-1e-8-chunked-2",  # pelvis seeded, 1-frame overlap, whole turns unwrapped
}
log = logging.getLogger(__name__)

Progress = Callable[[str, str], None]


def _cameras(session: Session, config: RunConfig) -> tuple[str, ...]:
    return select_cameras(session.camera_names, config.selection.cameras)


def step_triangulation(
    session: Session, trial: TrialSpec, out: Path, config: RunConfig
) -> dict[str, Any]:
    """Sync the cameras, triangulate and filter -> ``keypoints.trc``."""
    names = _cameras(session, config)
    tdir = trial_dir(out, trial)
    poses = [read_keypoints_npz(tdir / "pose" / f"{c}.npz") for c in names]
    fps = poses[0].fps
    if not fps:
        raise PipelineError(
            f"trial {trial.name}: the 2D keypoints carry no frame rate; add the cameras' "
            f'frame rate to the trial in session.json, e.g. "fps": 60 on trial {trial.name!r}'
        )
    kps = [p.to_markerflow() for p in poses]
    cams = [next(c for c in session.cameras if c.name == n) for n in names]
    people = [tdir / "pose" / f"{c}_people.npy" for c in names]
    if all(p.is_file() for p in people):
        # Several people in view. Sync needs the same person in every camera and selection
        # needs synced frames: select as if unsynced, sync on that, then select again.
        raw = [np.load(p) for p in people]
        n = min(len(r) for r in raw)
        first = apply_selection(
            [r[:n] for r in raw], select_across_cameras([r[:n] for r in raw], cams)
        )
        sync = synchronize_calibrated(first, cams, config.sync)
        candidates = trim_to_common_span(
            [r[: len(f)] for r, f in zip(raw, first, strict=True)], sync
        )
        kps = apply_selection(candidates, select_across_cameras(candidates, cams))
    else:
        sync = synchronize_calibrated(kps, cams, config.sync)
        kps = trim_to_common_span(kps, sync)
    stack = np.stack(kps)  # (C, T, 20, 3)
    tri_cfg = config.triangulation
    refined = refine_if_asked(
        stack, cams, tri_cfg.min_confidence, config.calibration, tri_cfg.views
    )
    cams = list(refined.cameras)  # triangulated with, and kept for the uncertainty step
    if refined.applied:
        save_cameras(tdir / REFINED_CALIBRATION, cams)
    else:
        (tdir / REFINED_CALIBRATION).unlink(missing_ok=True)  # a rerun's stale one
    tri = triangulate_trial(
        stack, cams, fps, tri_cfg.min_confidence, tri_cfg.max_reproj_px, tri_cfg.views
    )
    save_views(
        tdir / VIEWS_FILE,
        tri.views,
        list(names),
        fps,
        tri.threshold_px,
        calibration=cams if refined.applied else None,
    )
    filt = filter_trajectories(tri.points, fps, config.filter)
    traj = MarkerTrajectories.from_array(KEYPOINTS, filt.positions, fps)
    write_trc(tdir / "keypoints.trc", traj)
    return {
        "frames": traj.n_frames,
        "fps": fps,
        #: Frame 0 of keypoints.trc is this frame of each camera's own recording.
        "first_frame": {n: span[0] for n, span in zip(names, sync.common_span, strict=True)},
        "sync_method": sync.method,
        "sync": sync_report(names, sync),
        **tri.report,
        "calibration_refinement": refined.report,
        "gaps": [
            {
                "keypoint": KEYPOINTS[g.marker_index],
                "start_s": g.start_frame / fps,
                "duration_s": (g.stop_frame - g.start_frame) / fps,
                "filled": g.filled,
            }
            for g in filt.gaps
        ],
        "applied_cutoff_hz": filt.cutoff_hz,  # below filter.cutoff_hz when clipped
    }


def step_enhancement(
    session: Session, trial: TrialSpec, out: Path, config: RunConfig
) -> dict[str, Any]:
    """``keypoints.trc`` -> ``markers.trc`` (43 anatomical markers plus the keypoints), and the
    same points as ``markers.c3d``."""
    tdir = trial_dir(out, trial)
    keypoints = read_trc(tdir / "keypoints.trc")
    s = session.subject
    height_m, height = session_height(s.height_m, keypoints, height_path(out), trial.name)
    layout = pose_layout(out, trial, config.selection.cameras or session.camera_names)
    res = enhance(keypoints, height_m, s.mass_kg, config.enhancer, layout)
    markers = res.markers.merged(keypoints)
    write_trc(tdir / "markers.trc", markers)
    write_c3d(tdir / "markers.c3d", markers)
    return {
        "model": res.model,
        "version": res.version,
        "layout": layout,
        "features": res.features,
        "invalid_frames": int(len(res.invalid_frames)),
        "subject_height": height,
    }


def step_scaling(
    session: Session,
    out: Path,
    config: RunConfig | None = None,
    trials: Sequence[tuple[str, Path]] | None = None,
) -> dict[str, Any]:
    """The static trial's ``markers.trc`` (none: the standing frames of the dynamic trials',
    ``trials`` as ``(name, markers.trc)``, default those of the session in ``out``) ->
    ``model/scaled_lstm.osim``."""
    static = session.static_trial
    if trials is None:
        trials = [(t.name, trial_dir(out, t) / "markers.trc") for t in session.trials]
    sources = scaling_sources(
        None if static is None else trial_dir(out, static) / "markers.trc", trials
    )
    s = session.subject
    height_m = subject_height_m(out, s.height_m)  # given, or the first trial's estimate
    cfg = (config or RunConfig()).scaling
    scaled = scale_on_sources(sources, height_m, s.mass_kg, model_dir(out), "lstm", cfg)
    res = scaled.result
    return {
        "model_path": str(res.model_path),
        "scaled_on": scaled.source.describe(),
        "windows_refused": list(scaled.refused),
        "time_range_s": list(res.time_range_s),
        "implied_height_m": res.implied_height_m,
        "scale_factors": {k: list(v) for k, v in res.scale_factors.items()},
    }


def enhanced_frames_only(markers: MarkerTrajectories) -> MarkerTrajectories:
    """Blank every marker on frames whose anatomical markers could not all be enhanced, so
    IK skips them: solving those frames from the keypoints and arm markers alone gives
    confident-looking but wrong pelvis and lumbar angles."""
    anatomical = [i for i, n in enumerate(markers.names) if n in ANATOMICAL_MARKERS]
    bad = ~np.isfinite(markers.positions[:, anatomical]).all(axis=(1, 2))
    if not bad.any():
        return markers
    pos = markers.positions.copy()
    pos[bad] = np.nan
    return MarkerTrajectories(markers.names, pos, markers.rate_hz, markers.times)


def step_ik(
    session: Session,
    trial: TrialSpec,
    out: Path,
    model: Path | None = None,
    ik_workers: int = 1,
    config: RunConfig | None = None,
) -> dict[str, Any]:
    """``markers.trc`` + the scaled model (default: this output's) -> ``kinematics.mot``."""
    tdir = trial_dir(out, trial)
    model = model or scaled_model_path(out)
    if not model.is_file():
        why = (
            "the static trial failed" if session.static_trial else "the session has no static trial"
        )
        raise PipelineError(f"trial {trial.name}: no scaled model yet; {why}")
    markers = enhanced_frames_only(read_trc(tdir / "markers.trc"))
    chunked = run_ik_chunked(
        model,
        markers,
        tdir,
        name="kinematics",
        config=(config or RunConfig()).ik,
        workers=ik_workers,
    )
    res = chunked.result
    t0 = time.perf_counter()  # the bones' poses for the viewer: costs ~1-5% of the IK
    bodies = body_transforms(model, res.coordinates, log_path=res.log_path)
    write_body_transforms(tdir / BODIES_FILE, bodies, markers.rate_hz)
    body_s = time.perf_counter() - t0
    return {
        "workers": len(chunked.spans) or 1,
        "stitch_max_deg": chunked.stitch_max_deg,
        "frames": int(res.coordinates.values.shape[0]),
        "marker_rms_mm": {
            "mean": float(1000 * np.nanmean(res.marker_rms_m)),
            "max": float(1000 * np.nanmax(res.marker_rms_m)),
        },
        "skipped_frames": len(res.skipped_frames),
        "ik_solve_s": res.seconds,
        "body_transforms_s": body_s,
    }


def _working(trial: TrialSpec) -> dict[str, Any]:
    """A trial's results while its steps run: by step entry (``pose:<camera>``)."""
    return {"trial": trial.name, "kind": trial.kind, "steps": {}, "seconds": {}, "status": "done"}


def _finish(trial: TrialSpec, out: Path, config: RunConfig, work: dict[str, Any]) -> dict:
    """The trial's report (pipeline.report), written to its report.json; returned as JSON."""
    from importlib.metadata import version

    failure = {k: work[k] for k in ("failed_step", "error_type", "error") if k in work}
    report = trial_report(
        trial=trial.name,
        kind=trial.kind,
        results=work["steps"],
        seconds=work["seconds"],
        versions=report_versions(
            version("markerflow"),
            ALGORITHMS,
            work["steps"],
            config.enhancer.model,
            config.pose.model,
        ),
        config=config.to_dict(),
        status=work["status"],
        failure=failure,
        resources={"ik_workers": config.ik_workers},  # a resource: changes no result
    ).document()
    write_json_atomic(trial_dir(out, trial) / "report.json", report)
    return report


def process_trial(
    session: Session,
    trial: TrialSpec,
    out: Path,
    config: RunConfig,
    progress: Progress | None = None,
    steps: tuple[Step, ...] | None = None,
) -> dict[str, Any]:
    """Run the steps of one trial (default: the table's for its kind) and write its report; a
    PipelineError is recorded in the report, not raised."""
    return _finish(trial, out, config, _run_trial(session, trial, out, config, progress, steps))


def _run_trial(
    session: Session,
    trial: TrialSpec,
    out: Path,
    config: RunConfig,
    progress: Progress | None,
    steps: tuple[Step, ...] | None = None,
) -> dict[str, Any]:
    work = _working(trial)
    if steps is None:
        steps = steps_for(role(trial.kind), config)
    run_steps(work, _plan(steps, session, trial, out, config), trial, progress)
    return work


def _plan(
    steps: tuple[Step, ...], session: Session, trial: TrialSpec, out: Path, config: RunConfig
) -> Plan:
    return plan(steps, StepInputs(session, trial, out, config), partial(_cameras, session, config))


def run_steps(
    report: dict[str, Any],
    plan: Plan,
    trial: TrialSpec,
    progress: Progress | None = None,
) -> None:
    """Run ``plan`` in order into ``report``, stopping at the first PipelineError."""
    for name, run in plan:
        if report["status"] != "done":
            break
        if progress:
            progress(trial.name, name)
        t0 = time.perf_counter()
        try:
            report["steps"][name] = run()
        except PipelineError as exc:
            report.update(
                status="failed", failed_step=name, error_type=type(exc).__name__, error=str(exc)
            )
        finally:
            report["seconds"][name] = time.perf_counter() - t0


def _scaled_on_dynamic_trials(
    session: Session,
    dynamic: list[TrialSpec],
    out: Path,
    config: RunConfig,
    progress: Progress | None,
) -> dict[str, dict[str, Any]]:
    """No static trial: the dynamic trials up to their markers (in order: the first one's
    height estimate serves the rest), the once-per-session steps (scaling on the frames where
    they stand), then the rest of each (IK)."""
    before, shared, after = split_at_session(steps_for("self_scaling", config))
    works = {t.name: _run_trial(session, t, out, config, progress, before) for t in dynamic}
    scaling: dict[str, Any] = {"status": "done", "steps": {}, "seconds": {}}
    run_steps(scaling, _plan(shared, session, dynamic[0], out, config), dynamic[0], progress)
    reports = {}
    for t in dynamic:
        work = works[t.name]
        if scaling["status"] != "done" and work["status"] == "done":
            work.update({k: v for k, v in scaling.items() if k not in ("steps", "seconds")})
        work["steps"].update(scaling["steps"])
        work["seconds"].update(scaling["seconds"])
        run_steps(work, _plan(after, session, t, out, config), t, progress)
        reports[t.name] = _finish(t, out, config, work)
    return reports


def process_session(
    session: Session,
    out: Path,
    config: RunConfig | None = None,
    progress: Progress | None = None,
) -> dict[str, dict[str, Any]]:
    """The static trial first (it scales the model), then the dynamic trials, side by side
    in up to ``config.ik_workers`` processes that share those cores for their IK. With no
    static trial: every dynamic trial up to its markers, then scaling on the standing frames of them
    (its report goes into each dynamic trial's), then their IK."""
    config = config or RunConfig()
    out = Path(out)
    if session.subject.height_m is None:
        height_path(out).unlink(missing_ok=True)  # estimate afresh from these keypoints
    if config.ik_workers > 1:
        warm_up()  # the IK processes' server loads OpenSim while pose and sync run
    dynamic = [t for t in session.trials if t.kind == "dynamic"]
    if session.static_trial is None:
        return _scaled_on_dynamic_trials(session, dynamic, out, config, progress)
    reports = {
        session.static_trial.name: process_trial(
            session, session.static_trial, out, config, progress
        )
    }
    side_by_side = min(len(dynamic), config.ik_workers)
    if side_by_side <= 1:
        for t in dynamic:
            reports[t.name] = process_trial(session, t, out, config, progress)
        return reports
    # Each trial process gets its share of the cores for IK; progress is told per trial,
    # as each one finishes (a callback cannot cross into the other processes).
    share = replace(config, ik_workers=max(1, config.ik_workers // side_by_side))
    with process_pool(side_by_side) as pool:
        futures = {t.name: pool.submit(process_trial, session, t, out, share) for t in dynamic}
        for t in dynamic:
            reports[t.name] = futures[t.name].result()
            if progress:
                for step in reports[t.name]["seconds"]:
                    progress(t.name, step)
    return reports
