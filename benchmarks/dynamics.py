"""bench dynamics: ground reaction forces and joint moments from kinematics alone, against force
plates and OpenSim's inverse dynamics, on OpenSim's Gait10dof18musc walking example.

Input: the lab IK (``subject01_walk_IK.mot``, the seed paper's "laboratory" condition) on the
scaled model (``subject01.osim``); the force plates are used only to pick the gait cycle and to
score. One gait cycle, right heel strike to the next (the right plate's vertical force rising
through ``HEEL_STRIKE_N``), is solved in ``torque`` mode (pipeline.dynamics). The trial is on a
treadmill: the belt's speed is the stance feet's median backward speed (heel, toe and midfoot
markers over single support), and the floor is placed where the tracked kinematics get body
weight on average (``floor_height_m="auto"``; the plates' surface, y = -7.5 mm, is reported
beside it). Body weight is the model's mass x g;
height (for %BW·ht) is the static trial's Top.Head marker above that floor.

Scores, over the cycle, on the solution's mesh times (plates and reference ID interpolated):
the GRF RMSE per component (both feet pooled) and per foot vertical, and each foot's vertical
peak error (signed), in %BW; the joint-moment RMSE per DOF in %BW·ht for the solution's torques
and for inverse dynamics of the IK with the estimated loads; and, as a control of the scoring,
OpenSim's ID of the same IK with the lab's plates (near zero when the comparison is sound).

Run: ``python -m benchmarks.dynamics [--foot r|l] [--mesh-intervals 50] [--set FIELD=JSON]...
[--data DIR] [--out DIR] [--json FILE]`` (``main(argv)`` for the CLI; ``run`` and ``summary``).
Credit: the data and model are OpenSim's (opensim-models, Pipelines/Gait10dof18musc; model by
Ajay Seth after Delp et al. 1990 and Anderson and Pandy 1999/2001; CC BY 3.0).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import RunConfig
from pipeline.dynamics.contact import SIDES
from pipeline.dynamics.estimate import GRAVITY_M_S2, DynamicsOutputs, estimate_dynamics
from pipeline.dynamics.outputs import (
    LoadsTable,
    read_table,
    run_inverse_dynamics,
    solution_moments,
)
from pipeline.io.trc import read_trc
from pipeline.stage_configs import DynamicsConfig

DATA_DIR = Path(__file__).resolve().parents[2] / "shared/dynamics/opensim-gait10dof18musc"
MODEL, IK, PLATES, PLATES_XML, ID_REF = (
    "subject01.osim",
    "subject01_walk_IK.mot",
    "subject01_walk_grf.mot",
    "subject01_walk_grf.xml",
    "subject01_walk_ID.sto",
)
WALK_TRC, STATIC_TRC = "subject01_walk.trc", "subject01_static.trc"
#: The lab file's plate columns per foot (its ExternalLoads applies plate 1 to calcn_l).
PLATE_PREFIX = {"r": "", "l": "1_"}
PLATE_SURFACE_M = -0.0075
HEEL_STRIKE_N = 20.0
MOMENT_DOFS = (
    "hip_flexion_r",
    "hip_flexion_l",
    "knee_angle_r",
    "knee_angle_l",
    "ankle_angle_r",
    "ankle_angle_l",
    "lumbar_extension",
)
#: The reference ID's own low-pass filter (walk_Setup_ID.xml), for the control row.
REFERENCE_ID_FILTER_HZ = 6.0
TARGET_VGRF_PCT_BW = 10.0
TARGET_MOMENT_PCT_BWHT = 2.0
TARGET_SOLVE_S = 600.0


@dataclass(frozen=True)
class DynamicsBenchConfig:
    data_dir: Path = DATA_DIR
    mesh_intervals: int = 50
    #: Whose heel strikes bound the cycle: "r" (0.62-1.85 s) or "l" (1.25-2.46 s; held out of
    #: the settings' tuning, which was done on "r").
    foot: str = "r"
    dynamics: DynamicsConfig = field(default_factory=lambda: DynamicsConfig(mode="torque"))


@dataclass(frozen=True)
class DynamicsBench:
    """Scores (percent of body weight, or of body weight x height)."""

    foot: str
    window_s: tuple[float, float]
    belt_speed_m_s: float
    floor_height_m: float
    mass_kg: float
    height_m: float
    status: str
    iterations: int
    solve_s: float
    total_s: float
    mesh_intervals: int
    grf_rmse_pct_bw: dict[str, float]
    vgrf_rmse_pct_bw: dict[str, float]
    vgrf_peak_error_pct_bw: dict[str, float]
    moment_rmse_pct_bwht: dict[str, dict[str, float]]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def plate_forces(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The plates as times ``(T,)`` and per-foot forces ``(T, 2, 3)`` (N, ``SIDES`` order)."""
    plates = read_table(path)
    force = np.stack(
        [
            np.column_stack([plates.column(f"{PLATE_PREFIX[s]}ground_force_v{a}") for a in "xyz"])
            for s in SIDES
        ],
        axis=1,
    )
    return plates.times, force


def gait_cycle(times: np.ndarray, vertical_n: np.ndarray) -> tuple[float, float]:
    """The first heel strike to the next of one foot: its vertical force rising through
    ``HEEL_STRIKE_N``."""
    loaded = vertical_n > HEEL_STRIKE_N
    strikes = np.flatnonzero(~loaded[:-1] & loaded[1:]) + 1
    if len(strikes) < 2:
        raise ValueError("the plates hold fewer than two heel strikes of that foot")
    return float(times[strikes[0]]), float(times[strikes[1]])


def belt_speed(data_dir: Path) -> float:
    """The treadmill's speed: the median, over each foot's single-support phases and its heel,
    toe and midfoot markers, of the marker's backward speed (a line fitted to its x; the
    file's rounded times make frame-to-frame differences jitter, so frames / rate are used)."""
    walk = read_trc(data_dir / WALK_TRC)
    times, force = plate_forces(data_dir / PLATES)
    t = np.arange(len(walk.times)) / walk.rate_hz
    speeds = []
    for i, side in enumerate(SIDES):
        own = np.interp(t, times, force[:, i, 1]) > HEEL_STRIKE_N
        other = np.interp(t, times, force[:, 1 - i, 1]) < HEEL_STRIKE_N
        frames = np.flatnonzero(own & other)
        for phase in np.split(frames, np.flatnonzero(np.diff(frames) > 1) + 1):
            if len(phase) < 5:
                continue
            for marker in ("Heel", "Toe.Tip", "Midfoot.Sup", "Midfoot.Lat"):
                x = walk.positions[phase, walk.names.index(f"{side.upper()}.{marker}"), 0]
                speeds.append(-np.polyfit(t[phase], x, 1)[0])
    return float(np.median(speeds))


def subject_height(data_dir: Path) -> float:
    static = read_trc(data_dir / STATIC_TRC)
    return (
        float(np.nanmean(static.positions[:, static.names.index("Top.Head"), 1])) - PLATE_SURFACE_M
    )


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def moment_rmse(
    times: np.ndarray,
    names: tuple[str, ...],
    values: np.ndarray,
    reference: LoadsTable,
    scale: float,
) -> dict[str, float]:
    """Per DOF: RMSE of ``values`` ``(T, J)`` against the reference ID, over ``times``."""
    out = {}
    for dof in MOMENT_DOFS:
        column = f"{dof}_moment"
        if column not in names:
            continue
        ref = np.interp(times, reference.times, reference.column(column))
        out[dof] = 100 * rmse(values[:, names.index(column)], ref) / scale
    return out


def run(config: DynamicsBenchConfig | None = None, workdir: Path | None = None) -> DynamicsBench:
    cfg = config or DynamicsBenchConfig()
    data = cfg.data_dir
    plate_t, plate_f = plate_forces(data / PLATES)
    start, end = gait_cycle(plate_t, plate_f[:, SIDES.index(cfg.foot), 1])
    with tempfile.TemporaryDirectory(prefix="markerflow-bench-dyn-") as tmp:
        out = Path(workdir or tmp)
        dyn = replace(
            cfg.dynamics,
            mode="torque",
            window_start_s=start,
            window_end_s=end,
            mesh_intervals=cfg.mesh_intervals,
            belt_speed_m_s=belt_speed(data),
        )
        result = estimate_dynamics(data / MODEL, data / IK, dyn, out, name="walk")
        lab_id = run_inverse_dynamics(
            data / MODEL,
            data / IK,
            _lab_loads_xml(data, out),
            result.tracking.window_s,
            out / "walk_lab_id.sto",
            REFERENCE_ID_FILTER_HZ,
        )
        return score(result, cfg, dyn, read_table(lab_id), plate_t, plate_f)


def _lab_loads_xml(data_dir: Path, out: Path) -> Path:
    """The lab's ExternalLoads file, pointed at its plates by absolute path."""
    text = (data_dir / PLATES_XML).read_text()
    text = text.replace(
        f"<datafile>{PLATES}</datafile>", f"<datafile>{data_dir / PLATES}</datafile>"
    )
    path = out / "lab_grf.xml"
    path.write_text(text)
    return path


def score(
    result: DynamicsOutputs,
    cfg: DynamicsBenchConfig,
    dyn: DynamicsConfig,
    lab_id: LoadsTable,
    plate_t: np.ndarray,
    plate_f: np.ndarray,
) -> DynamicsBench:
    data = cfg.data_dir
    weight = result.body_weight_n
    height = subject_height(data)
    loads = result.loads
    t = loads.times
    plates = np.stack(
        [
            np.column_stack([np.interp(t, plate_t, plate_f[:, i, a]) for a in range(3)])
            for i in range(2)
        ],
        axis=1,
    )
    grf = {
        axis: 100 * rmse(loads.force_n[:, :, a], plates[:, :, a]) / weight
        for a, axis in enumerate("xyz")
    }
    vgrf = {
        s: 100 * rmse(loads.force_n[:, i, 1], plates[:, i, 1]) / weight for i, s in enumerate(SIDES)
    }
    peaks = {
        s: 100 * (loads.force_n[:, i, 1].max() - plates[:, i, 1].max()) / weight
        for i, s in enumerate(SIDES)
    }
    reference = read_table(data / ID_REF)
    scale = weight * height
    m_times, m_names, m_values = solution_moments(result.tracking)
    estimated_id = read_table(result.id_sto)
    moments = {
        "tracking torques": moment_rmse(m_times, m_names, m_values, reference, scale),
        "ID, estimated loads": _id_rmse(estimated_id, reference, scale, result.tracking.window_s),
        "ID, lab plates (control)": _id_rmse(lab_id, reference, scale, result.tracking.window_s),
    }
    return DynamicsBench(
        foot=cfg.foot,
        window_s=result.tracking.window_s,
        belt_speed_m_s=dyn.belt_speed_m_s,
        floor_height_m=result.tracking.contact.floor_height_m,
        mass_kg=weight / GRAVITY_M_S2,
        height_m=height,
        status=result.tracking.status,
        iterations=result.tracking.iterations,
        solve_s=result.tracking.solve_s,
        total_s=result.seconds,
        mesh_intervals=result.tracking.mesh_intervals,
        grf_rmse_pct_bw=grf,
        vgrf_rmse_pct_bw=vgrf,
        vgrf_peak_error_pct_bw=peaks,
        moment_rmse_pct_bwht=moments,
    )


def _id_rmse(
    table: LoadsTable, reference: LoadsTable, scale: float, window: tuple[float, float]
) -> dict[str, float]:
    inside = (table.times >= window[0]) & (table.times <= window[1])
    return moment_rmse(table.times[inside], table.names, table.values[inside], reference, scale)


def _verdict(value: float, target: float) -> str:
    return "yes" if value <= target else "NO"


def summary(bench: DynamicsBench) -> str:
    b = bench
    ok = _verdict
    lines = [
        f"window {b.window_s[0]:.3f}-{b.window_s[1]:.3f} s ({b.foot} heel strike to {b.foot} "
        f"heel strike), belt {b.belt_speed_m_s:.3f} m/s, floor {1000 * b.floor_height_m:+.1f} mm "
        f"(plates {1000 * PLATE_SURFACE_M:+.1f} mm), {b.mass_kg:.1f} kg, {b.height_m:.3f} m",
        f"solve: {b.status}, {b.iterations} iterations, {b.solve_s:.0f} s "
        f"({b.mesh_intervals} mesh intervals; whole step {b.total_s:.0f} s; "
        f"target <= {TARGET_SOLVE_S:.0f} s: {ok(b.solve_s, TARGET_SOLVE_S)})",
        "",
        "| GRF (%BW) | RMSE | target |",
        "|---|---|---|",
    ]
    for axis, value in b.grf_rmse_pct_bw.items():
        target = (
            f"<= {TARGET_VGRF_PCT_BW:g}: {ok(value, TARGET_VGRF_PCT_BW)}" if axis == "y" else ""
        )
        note = " (planar model: 0)" if axis == "z" else ""
        lines.append(f"| {axis} (both feet){note} | {value:.1f} | {target} |")
    for side, value in b.vgrf_rmse_pct_bw.items():
        lines.append(f"| vertical, {side} foot | {value:.1f} | |")
    for side, value in b.vgrf_peak_error_pct_bw.items():
        lines.append(f"| vertical peak error, {side} foot (signed) | {value:+.1f} | |")
    sources = list(b.moment_rmse_pct_bwht)
    lines += ["", "| moment RMSE (%BW·ht) | " + " | ".join(sources) + " |"]
    lines.append("|---|" + "---|" * len(sources))
    for dof in MOMENT_DOFS:
        cells = []
        for source in sources:
            value = b.moment_rmse_pct_bwht[source].get(dof)
            cells.append("" if value is None else f"{value:.2f}")
        lines.append(f"| {dof} | " + " | ".join(cells) + " |")
    for source in sources[:2]:
        worst = max(v for d, v in b.moment_rmse_pct_bwht[source].items() if d != "lumbar_extension")
        lines.append(
            f"{source}: worst hip/knee/ankle {worst:.2f} %BW·ht, target <= "
            f"{TARGET_MOMENT_PCT_BWHT:g}: {ok(worst, TARGET_MOMENT_PCT_BWHT)}"
        )
    lines.append(
        "ID's lumbar moment is computed from the torso down and needs no foot loads (it differs "
        "from the reference by the filter only); the control row is OpenSim's ID with the "
        "plates at the reference's 6 Hz: the scoring itself adds no error."
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> DynamicsBench:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA_DIR)
    parser.add_argument("--foot", choices=SIDES, default="r", help="whose gait cycle")
    parser.add_argument("--mesh-intervals", type=int, default=DynamicsBenchConfig.mesh_intervals)
    parser.add_argument("--out", type=Path, default=None, help="keep the outputs here")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a DynamicsConfig field (a JSON value), e.g. --set effort_weight=0.01",
    )
    args = parser.parse_args(argv)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    # Through the run config's one validator, as a run's settings are.
    dynamics = RunConfig.from_dict({"dynamics": {"mode": "torque", **overrides}}).dynamics
    bench = run(
        DynamicsBenchConfig(
            data_dir=args.data,
            mesh_intervals=args.mesh_intervals,
            foot=args.foot,
            dynamics=dynamics,
        ),
        args.out,
    )
    print(summary(bench))
    if args.json:
        args.json.write_text(json.dumps(bench.to_dict(), indent=2, default=float) + "\n")
    return bench


if __name__ == "__main__":
    main()
