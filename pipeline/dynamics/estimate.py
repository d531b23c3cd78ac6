"""The dynamics step's body: track the IK, then write the loads, the joint moments, inverse
dynamics with the estimated loads (file layouts: pipeline.dynamics.outputs) and
``<name>_dynamics.json``: the solver's status, iterations and time, with the config."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pipeline.dynamics.config import DynamicsConfig
from pipeline.dynamics.outputs import (
    GroundLoads,
    ground_loads,
    run_inverse_dynamics,
    write_external_loads_xml,
    write_grf_mot,
    write_moments_sto,
)
from pipeline.dynamics.tracking import TrackingResult, track
from pipeline.io.atomic import write_json_atomic
from pipeline.io.mot import read_mot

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
) -> DynamicsOutputs:
    """Loads and moments for ``ik_mot`` (degrees/metres, the scaled model's coordinates) on
    the scaled model, over the config's window. Raises DynamicsError on any failure."""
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
    summary_json = write_json_atomic(out / f"{name}_dynamics.json", solve_summary(result, config))
    return DynamicsOutputs(
        tracking=result,
        loads=loads,
        grf_mot=grf_mot,
        grf_xml=grf_xml,
        moments_sto=moments,
        id_sto=id_sto,
        summary_json=summary_json,
        body_weight_n=mass * GRAVITY_M_S2,
        seconds=time.perf_counter() - start,
    )


def solve_summary(result: TrackingResult, config: DynamicsConfig) -> dict[str, Any]:
    """What the run records of the solve (``<name>_dynamics.json``), with the config it ran."""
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
