"""The dynamics step's body: track the IK, then write the loads, the joint moments, inverse
dynamics with the estimated loads (file layouts: pipeline.dynamics.outputs) and
``<name>.json``: the solver's status, iterations and time, with the config, and the loads and
moments normalised (%BW, %BW·ht) as the dashboard plots them."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.dynamics.contact import SIDES
from pipeline.dynamics.outputs import (
    GroundLoads,
    ground_loads,
    read_table,
    run_inverse_dynamics,
    write_external_loads_xml,
    write_grf_mot,
    write_moments_sto,
)
from pipeline.dynamics.tracking import TrackingResult, track
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import read_mot
from pipeline.stage_configs import DynamicsConfig

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True, eq=False)
class DynamicsOutputs:
    """Everything one dynamics run wrote, with the solve it came from; ``body_weight_n``
    (the model's mass x g) is what %BW divides by."""

    tracking: TrackingResult
    loads: GroundLoads
    grf_mot: Path
    grf_xml: Path
    moments_sto: Path
    id_sto: Path
    summary_json: Path
    body_weight_n: float
    seconds: float


def estimate_dynamics(
    model_path: Path | str,
    ik_mot: Path | str,
    config: DynamicsConfig,
    out_dir: Path | str,
    name: str = "trial",
    height_m: float | None = None,
) -> DynamicsOutputs:
    """Loads and moments for ``ik_mot`` (degrees/metres, the scaled model's coordinates) on
    the scaled model, over the config's window; ``height_m`` normalises the moments
    (%BW·ht; None: in N·m only). Raises DynamicsError on any failure."""
    start = time.perf_counter()
    out = Path(out_dir)
    coords = read_mot(ik_mot)
    result = track(model_path, coords, config, out, name)
    loads = ground_loads(result)
    grf_mot = write_grf_mot(out / f"{name}_grf.mot", loads)
    grf_xml = write_external_loads_xml(out / f"{name}_grf.xml", grf_mot)
    moments = write_moments_sto(out / f"{name}_moments.sto", result)
    id_sto = run_inverse_dynamics(
        model_path,
        ik_mot,
        grf_xml,
        result.window_s,
        out / f"{name}_id.sto",
        config.coordinate_filter_hz,
    )
    mass = result.model.getTotalMass(result.model.initSystem())
    body_weight = mass * GRAVITY_M_S2
    summary = {
        **solve_summary(result, config),
        **normalised(loads, moments, id_sto, body_weight, height_m),
    }
    summary_json = write_json_atomic(out / f"{name}.json", summary)
    return DynamicsOutputs(
        tracking=result,
        loads=loads,
        grf_mot=grf_mot,
        grf_xml=grf_xml,
        moments_sto=moments,
        id_sto=id_sto,
        summary_json=summary_json,
        body_weight_n=body_weight,
        seconds=time.perf_counter() - start,
    )


def solve_summary(result: TrackingResult, config: DynamicsConfig) -> dict[str, Any]:
    """What the run records of the solve (``<name>.json``), with the config it ran."""
    return {
        "status": result.status,
        "success": result.success,
        "iterations": result.iterations,
        "solve_s": result.solve_s,
        "window_s": list(result.window_s),
        "solved_window_s": list(result.solved_window_s),
        "mesh_intervals": result.mesh_intervals,
        "floor_height_m": result.contact.floor_height_m,
        "config": asdict(config),
    }


def _rounded(values: np.ndarray, scale: float) -> list[float]:
    return [round(float(v), 3) for v in values * scale]


def normalised(
    loads: GroundLoads,
    moments_sto: Path,
    id_sto: Path,
    body_weight_n: float,
    height_m: float | None,
) -> dict[str, Any]:
    """Per foot the force on it in %BW (x forward, y up, z right, as the kinematics' ground),
    its vertical peak, and each joint's moment in %BW·ht from the solve's torques and from
    inverse dynamics with the estimated loads (rotational coordinates; no height: N·m)."""
    to_bw = 100.0 / body_weight_n
    grf = {
        side: {a: _rounded(loads.force_n[:, i, k], to_bw) for k, a in enumerate("xyz")}
        for i, side in enumerate(SIDES)
    }
    peaks = {
        side: round(float(loads.force_n[:, i, 1].max() * to_bw), 2) for i, side in enumerate(SIDES)
    }
    to_bw_ht = to_bw / height_m if height_m else 1.0

    def moments(path: Path) -> tuple[list[float], dict[str, list[float]]]:
        table = read_table(path)
        cols = {
            n.removesuffix("_moment"): _rounded(table.values[:, j], to_bw_ht)
            for j, n in enumerate(table.names)
            if n.endswith("_moment") and not n.startswith("pelvis_t")
        }
        return [round(float(t), 4) for t in table.times], cols

    tracking_times, tracking = moments(moments_sto)
    id_times, inverse = moments(id_sto)
    return {
        "body_weight_n": round(body_weight_n, 2),
        "height_m": height_m,
        "moment_unit": "%BW*ht" if height_m else "N*m",
        "peak_vertical_grf_pct_bw": peaks,
        "series": {
            "times_s": [round(float(t), 4) for t in loads.times],
            "grf_pct_bw": grf,
            "moments_times_s": tracking_times,
            "moments": tracking,
            "id_times_s": id_times,
            "id_moments": inverse,
        },
    }
