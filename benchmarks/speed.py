"""`markerflow bench speed`: what everything after pose costs, against IK and Pose2Sim.

Input, in this order of preference:

* a markerflow session directory (``SESSION_DIR``) whose trials give 2D keypoints;
* the real Pose2Sim demo (``--demo-keypoints DIR --calibration FILE``): one trial of BODY_25
  keypoints per camera, used as the dynamic trial and, since the demo has no static trial, as
  the trial scaling is fitted on (over all its frames, as Pose2Sim scales);
* else a synthetic session (a static and a walking trial seen by two virtual cameras).

With ``multi_person``, the demo's keypoints get a second person in some frames of some
cameras (:func:`add_bystander`): the path `process` takes on such input (subject selection
across cameras before and after sync) is then the one timed.

Measured in one run, interleaved ``repeats`` times (medians reported): per step on the dynamic
trial (keypoint loading, triangulation with sync and filtering, enhancement, scaling, IK on 1
core and on ``ik_workers`` cores), ``post_pose_over_ik`` (triangulation + enhancement + IK on
every core, over that IK), ``ik_speedup_2_vs_1_cores`` and, when a Pose2Sim 0.10.49 venv is
given (``--pose2sim-python``), Pose2Sim's triangulation, filtering, marker augmentation and
kinematics on the same keypoints (benchmarks.pose2sim_run), ``pose2sim_seconds`` and
``speedup_vs_pose2sim`` (markerflow's triangulation + enhancement + scaling + IK, the same
stages). Also the CLI's start-up per command (benchmarks.cli_startup) and OpenSim's model
loading, the fixed costs of ``process``.

Timings share the machine with whatever else runs: ratios from one run are side by side, but
on a loaded machine the IK speed-up is bounded by the cores actually free. ``load_avg`` hints
at that; just before each repeat's IK, ``parallel_cpu_n_vs_1`` measures the free cores and
``parallel_ik_throughput_n_vs_1`` the IK work they really do together
(benchmarks.parallel_capacity), which bounds the speed-up. IK on 1 and on ``ik_workers``
cores then runs ``ik_pairs`` times side by side, and ``ik_speedup_2_vs_1_cores`` is the
median of the pairs' ratios: on the shared virtual machine this was measured on, the speed of
a core drifted by tens of percent within a minute, so a ratio of two medians taken 30 s apart
mixed the drift in.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from benchmarks.cli_startup import cli_startup, process_wall
from benchmarks.demo_inputs import add_bystander, demo_session
from benchmarks.parallel_capacity import parallel_cpu, parallel_ik_throughput, start_pool
from pipeline.config import PoseChoice, RunConfig
from pipeline.errors import StaticTrialError
from pipeline.io.trc import read_trc
from pipeline.opensim.ik_chunks import run_ik_chunked
from pipeline.opensim.scaling import scale_model
from pipeline.outputs import trial_dir
from pipeline.run.pose_step import step_pose
from pipeline.run.process import (
    enhanced_frames_only,
    step_enhancement,
    step_scaling,
    step_triangulation,
)
from pipeline.session import Session, load_session
from pipeline.stage_configs import SyncConfig
from pipeline.uncertainty.step import step_uncertainty

Progress = Callable[[str], None]


@dataclass(frozen=True)
class SpeedBenchConfig:
    session_dir: Path | None = None
    demo_keypoints: Path | None = None
    calibration: Path | None = None
    repeats: int = 2
    ik_workers: int = 2
    #: IK on 1 and on ``ik_workers`` cores, side by side, this many times per repeat.
    ik_pairs: int = 3
    #: Python of a venv with pose2sim==0.10.49 (and opensim); None: Pose2Sim is not run.
    pose2sim_python: Path | None = None
    workdir: Path | None = None
    height_m: float = 1.72  # the Pose2Sim demo's subject (its Config.toml leaves it 'auto')
    #: Demo input only: add a second person to some cameras' keypoints (add_bystander).
    multi_person: bool = False
    mass_kg: float = 70.0
    extra: dict[str, Any] = field(default_factory=dict)


def synthetic_session(out: Path, seed: int = 3) -> Path:
    """A static and a 3 s walking trial, 2D keypoints of two virtual cameras, no noise."""
    from pipeline.camera import cameras_to_dict
    from pipeline.synthetic.trials import synthesize_trial
    from pipeline.synthetic.views import fixed_pair, write_keypoint_upload

    cams = fixed_pair()
    trials, subject = [], None
    for name, motion, kind in (("static", "static", "static"), ("walk", "walk", "dynamic")):
        trial = synthesize_trial(motion, seed, rate_hz=60.0, duration_s=3.0)
        subject = trial.subject
        kp = {}
        for cam in cams:
            path = out / "kp" / f"{name}_{cam.name}.npz"
            path.parent.mkdir(parents=True, exist_ok=True)
            write_keypoint_upload(trial.keypoints_clean, cam, path, "synthetic")
            kp[cam.name] = str(path.relative_to(out))
        trials.append({"name": name, "kind": kind, "keypoints": kp})
    assert subject is not None
    doc = {
        "format": "markerflow-session",
        "version": 1,
        "subject": {"height_m": subject.height_m, "mass_kg": subject.mass_kg, "sex": None},
        "calibration": cameras_to_dict(cams),
        "trials": trials,
    }
    (out / "session.json").write_text(json.dumps(doc, indent=2))
    return out


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _scale(session: Session, out: Path, whole_trial: bool) -> tuple[Path, str]:
    """Scale on the static trial's stillest window, or on all of it (the demo's trial never
    stands still, and Pose2Sim scales on the whole trial too)."""
    if not whole_trial:
        try:
            return Path(step_scaling(session, out)["model_path"]), "stillest window"
        except StaticTrialError:
            pass
    static = read_trc(trial_dir(out, session.static_trial) / "markers.trc")
    span = (float(static.times[0]), float(static.times[-1]))
    s = session.subject
    res = scale_model(static, s.height_m, s.mass_kg, out / "model", time_range=span)
    return res.model_path, "whole trial"


def markerflow_once(
    session: Session, out: Path, ik_workers: int, ik_pairs: int = 1
) -> dict[str, Any]:
    """Every step after pose on the dynamic trial, scaling, and IK on 1 and N cores
    (``ik_pairs`` times each, side by side)."""
    # The session's own sync, as `process` runs it (the demo's cameras are hardware-synced).
    sync = SyncConfig(method=session.sync_method())
    config = RunConfig(pose=PoseChoice("stub"), sync=sync, ik_workers=ik_workers)
    dynamic = next(t for t in session.trials if t.kind == "dynamic")
    static = session.static_trial
    same = static.sources == dynamic.sources
    seconds: dict[str, float] = {}
    for trial in (dynamic,) if same else (static, dynamic):
        _, load_s = _timed(
            lambda trial=trial: [step_pose(session, trial, c, out, config) for c in trial.sources]
        )
        _, tri_s = _timed(lambda trial=trial: step_triangulation(session, trial, out, config))
        _, enh_s = _timed(lambda trial=trial: step_enhancement(session, trial, out, config))
        if trial is dynamic:
            seconds.update(keypoint_loading=load_s, triangulation=tri_s, enhancement=enh_s)
    if same:  # scaling reads the static trial's markers: the dynamic trial's own
        sdir, ddir = trial_dir(out, static), trial_dir(out, dynamic)
        sdir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(ddir / "markers.trc", sdir / "markers.trc")
    (model, window), seconds["scaling"] = _timed(lambda: _scale(session, out, same))
    markers = enhanced_frames_only(read_trc(trial_dir(out, dynamic) / "markers.trc"))
    # Just before the IK: the free cores, and the IK work they really do, change by the second.
    parallel = parallel_cpu(ik_workers)
    throughput = parallel_ik_throughput(model, markers, out / "capacity", ik_workers)
    # IK on 1 and on N cores, in pairs of neighbouring runs (the order alternating): the
    # machine's speed drifts by tens of percent within a minute, less within a pair.
    runs: dict[int, list[float]] = {1: [], ik_workers: []}
    solved = {}
    for k in range(ik_pairs):
        for w in (1, ik_workers) if k % 2 == 0 else (ik_workers, 1):
            solved[w], t = _timed(
                lambda w=w: run_ik_chunked(
                    model, markers, out / f"ik{w}", name="kinematics", workers=w
                )
            )
            runs[w].append(t)
    one, many = solved[1], solved[ik_workers]
    seconds["ik_1_core"] = statistics.median(runs[1])
    seconds["ik_n_cores"] = statistics.median(runs[ik_workers])
    # The uncertainty step at its default, on the N-core IK's result (as `process` runs it).
    shutil.copyfile(many.result.mot_path, trial_dir(out, dynamic) / "kinematics.mot")
    unc, seconds["uncertainty"] = _timed(
        lambda: step_uncertainty(session, dynamic, out, config, model)
    )
    # Sync alone, side by side: today's full lag scan against the default lag search (the
    # triangulation step again, on the same 2D keypoints; its outputs are not read after).
    for method in ("reprojection", "auto"):
        sync_config = replace(config, sync=SyncConfig(method=method))
        _, seconds[f"triangulation_sync_{method}"] = _timed(
            lambda c=sync_config: step_triangulation(session, dynamic, out, c)
        )
    return {
        "seconds": seconds,
        "frames": int(markers.n_frames),
        "scaling_window": window,
        "parallel_cpu": parallel,
        "parallel_ik_throughput": throughput,
        "ik_pair_speedups": [a / b for a, b in zip(runs[1], runs[ik_workers], strict=True)],
        "uncertainty_ik_frames": [unc["ik_frames"], unc["ik_frames_of_trial"]],
        "chunks": len(many.spans) or 1,
        "stitch_max_deg": many.stitch_max_deg,
        "ik_max_diff_deg": float(
            abs(one.result.coordinates.values - many.result.coordinates.values).max()
        ),
    }


def _median(rows: list[dict[str, float]]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def run(config: SpeedBenchConfig, progress: Progress | None = None) -> dict[str, Any]:
    say = progress or (lambda _m: None)
    tmp = Path(config.workdir or tempfile.mkdtemp(prefix="markerflow-bench-speed-"))
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        if config.session_dir is not None:
            kind, root = "session", config.session_dir
        elif config.demo_keypoints is not None and config.calibration is not None:
            kind = "pose2sim-demo"
            keypoints = config.demo_keypoints
            if config.multi_person:
                kind = "pose2sim-demo-two-people"
                keypoints = add_bystander(keypoints, config.calibration, tmp / "two-people")
            root = demo_session(
                keypoints,
                config.calibration,
                tmp / "session",
                config.height_m,
                config.mass_kg,
            )
        else:
            kind, root = "synthetic", synthetic_session(tmp / "session")
        session = load_session(root)
        p2s_project = None
        if config.pose2sim_python is not None:
            from benchmarks.pose2sim_run import prepare_project

            p2s_project = prepare_project(session, tmp / "pose2sim", config.pose2sim_python)
            # As a user runs the recording: its one trial, no static trial (the demo has none;
            # the model scales on the trial's stillest window), the whole command timed.
            whole_root = root
            if kind.startswith("pose2sim-demo"):
                whole_root = demo_session(
                    keypoints,
                    config.calibration,
                    tmp / "whole-session",
                    config.height_m,
                    config.mass_kg,
                    static=False,
                )
        # The IK processes' fork server imports OpenSim once per process (process() starts it
        # while pose and sync run); timed apart, so the IK timings are of a warm pool.
        _, pool_start = _timed(start_pool)
        load_start = os.getloadavg()
        mf_rows, p2s_rows, details, parallel, throughput = [], [], [], [], []
        whole: list[float] = []
        pair_speedups: list[float] = []
        for i in range(config.repeats):
            say(f"repeat {i + 1}/{config.repeats}: markerflow")
            res = markerflow_once(session, tmp / f"mf{i}", config.ik_workers, config.ik_pairs)
            mf_rows.append(res["seconds"])
            parallel.append(res.pop("parallel_cpu"))
            throughput.append(res.pop("parallel_ik_throughput"))
            pair_speedups += res.pop("ik_pair_speedups")
            details.append({k: v for k, v in res.items() if k != "seconds"})
            if p2s_project is not None:
                from benchmarks.pose2sim_run import run_pose2sim

                say(f"repeat {i + 1}/{config.repeats}: Pose2Sim")
                p2s_rows.append(run_pose2sim(config.pose2sim_python, p2s_project))
                say(f"repeat {i + 1}/{config.repeats}: markerflow process, a fresh process")
                whole.append(process_wall(whole_root, tmp / f"whole{i}", config.ik_workers))
        say("fixed costs: CLI start-up")
        startup = cli_startup(root)
        s = _median(mf_rows)
        post_pose = s["triangulation"] + s["enhancement"] + s["ik_n_cores"]
        same_stages = s["triangulation"] + s["enhancement"] + s["scaling"] + s["ik_n_cores"]
        out: dict[str, Any] = {
            "input": {
                "kind": kind,
                "session": str(root),
                "cameras": len(session.cameras),
                "sync_method": session.sync_method(),
            },
            "frames": details[0]["frames"],
            "repeats": config.repeats,
            "ik_workers": config.ik_workers,
            "cpu_count": os.cpu_count(),
            "load_avg": {"start": load_start, "end": os.getloadavg()},
            "seconds": s,
            "seconds_per_repeat": mf_rows,
            "post_pose_over_ik": post_pose / s["ik_n_cores"],
            # The uncertainty step's extra cost, against the IK it follows (goal: <= 1).
            "uncertainty_over_ik": s["uncertainty"] / s["ik_n_cores"],
            # The same with the lag search, as for cameras that are not hardware-synced.
            "post_pose_over_ik_sync_auto": (
                post_pose - s["triangulation"] + s["triangulation_sync_auto"]
            )
            / s["ik_n_cores"],
            # The median over every side-by-side pair of runs, not a ratio of two medians.
            "ik_speedup_2_vs_1_cores": statistics.median(pair_speedups),
            "ik_speedup_per_pair": pair_speedups,
            "parallel_cpu_n_vs_1": statistics.median(parallel),
            "parallel_cpu_per_repeat": parallel,
            "parallel_ik_throughput_n_vs_1": statistics.median(throughput),
            "parallel_ik_throughput_per_repeat": throughput,
            "markerflow_seconds": same_stages,
            # Best of 5 fresh processes: `--help`, `process --help`, and `process SESSION`
            # until its own function is entered (benchmarks.cli_startup).
            "cli_startup_s": startup,
            "ik_pool_start_s": pool_start,
            "details": details,
            # [full lag scan, default lag search]: the triangulation step with each sync method
            "sync_seconds_full_vs_new": [
                s["triangulation_sync_reprojection"],
                s["triangulation_sync_auto"],
            ],
            "pose2sim_seconds": None,
            "speedup_vs_pose2sim": None,
        }
        if p2s_rows:
            p = _median(p2s_rows)
            out["pose2sim_stage_seconds"] = p
            out["pose2sim_seconds_per_repeat"] = p2s_rows
            out["pose2sim_seconds"] = p["total"]
            out["speedup_vs_pose2sim"] = p["total"] / same_stages
            # Whole commands, each a fresh process as a user runs it: Pose2Sim's post-pose
            # run against `markerflow process` (pose read from the same keypoints).
            out["process_wall_s"] = statistics.median(whole)
            out["process_wall_per_repeat"] = whole
            out["pose2sim_wall_s"] = p["wall_s"]
            out["whole_speedup_vs_pose2sim"] = p["wall_s"] / statistics.median(whole)
        return out
    finally:
        if config.workdir is None:
            shutil.rmtree(tmp, ignore_errors=True)


def summary(result: dict[str, Any]) -> str:
    s = result["seconds"]
    lines = [
        f"# bench speed: {result['input']['kind']} input, {result['frames']} frames, "
        f"{result['input']['cameras']} cameras, median of {result['repeats']}",
        "",
        "| step (dynamic trial) | seconds |",
        "|---|---|",
        *(f"| {k} | {v:.3f} |" for k, v in s.items()),
        "",
        f"post_pose_over_ik: {result['post_pose_over_ik']:.2f} (sync "
        f"{result['input']['sync_method']}; with the lag search, 'auto': "
        f"{result['post_pose_over_ik_sync_auto']:.2f})",
        f"ik_speedup_2_vs_1_cores: {result['ik_speedup_2_vs_1_cores']:.2f} "
        f"({result['ik_workers']} workers; load average {result['load_avg']['start'][0]:.1f} "
        f"on {result['cpu_count']} cores; {result['ik_workers']} busy processes got "
        f"{result['parallel_cpu_n_vs_1']:.2f}x one's CPU and did "
        f"{result['parallel_ik_throughput_n_vs_1']:.2f}x one's IK work), median of "
        f"{len(result['ik_speedup_per_pair'])} side-by-side pairs: "
        + ", ".join(f"{x:.2f}" for x in result["ik_speedup_per_pair"]),
        f"uncertainty step: {s['uncertainty']:.2f} s, {result['uncertainty_over_ik']:.2f}x "
        "the IK it follows (its re-solves' IK frames against the trial's: "
        f"{result['details'][0]['uncertainty_ik_frames']})",
        "markerflow (triangulation + enhancement + scaling + IK): "
        f"{result['markerflow_seconds']:.2f} s",
        "CLI start-up (best of 5): "
        + ", ".join(f"{k} {v:.2f} s" for k, v in result["cli_startup_s"].items()),
        "sync (triangulation step), full lag scan vs default lag search: "
        + " vs ".join(f"{v:.2f} s" for v in result["sync_seconds_full_vs_new"]),
    ]
    if result["pose2sim_seconds"] is not None:
        lines.append(
            f"Pose2Sim 0.10.49 (same stages): {result['pose2sim_seconds']:.2f} s; markerflow is "
            f"{result['speedup_vs_pose2sim']:.2f}x faster"
        )
        lines.append(
            f"whole commands, fresh processes: Pose2Sim's post-pose run "
            f"{result['pose2sim_wall_s']:.2f} s, markerflow process {result['process_wall_s']:.2f} "
            f"s: {result['whole_speedup_vs_pose2sim']:.2f}x (load average "
            f"{result['load_avg']['start'][0]:.1f})"
        )
    else:
        lines.append("Pose2Sim: not run (give --pose2sim-python)")
    return "\n".join(lines)
