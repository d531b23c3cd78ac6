"""The dynamics step's wiring and formats on a reduced problem: OpenSim's walking example (the
part of it in tests/data, CC BY 3.0, see its README), 0.2 s of right stance on 10 mesh
intervals at a loose tolerance. Accuracy is bench dynamics' job."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.config import RunConfig
from pipeline.dynamics.contact import (
    REFERENCE_FOOT_SCALE,
    REFERENCE_SITES,
    SIDES,
    contact_force_paths,
)
from pipeline.dynamics.estimate import DynamicsOutputs, estimate_dynamics
from pipeline.dynamics.outputs import read_table
from pipeline.dynamics.tracking import TIME_GRID_S, TrackingResult, build_model, track
from pipeline.errors import ConfigError, DynamicsError, PipelineError
from pipeline.io.mot import read_mot
from pipeline.opensim.setup import opensim_log
from pipeline.stage_configs import DynamicsConfig

DATA = Path(__file__).resolve().parents[2] / "data/opensim-gait10dof18musc"
MODEL, IK = DATA / "subject01.osim", DATA / "subject01_walk_IK.mot"
PLATES, REFERENCE_ID = DATA / "subject01_walk_grf.mot", DATA / "subject01_walk_ID.sto"


#: Right foot in stance throughout (plates: right on 0.62-1.41 s, left off at 0.79 s).
REDUCED = DynamicsConfig(
    mode="torque",
    window_start_s=0.7,
    window_end_s=0.9,
    mesh_intervals=10,
    padding_s=0.05,
    convergence_tolerance=1e-2,
    constraint_tolerance=1e-2,
    belt_speed_m_s=1.13,
)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> DynamicsOutputs:
    return estimate_dynamics(MODEL, IK, REDUCED, tmp_path_factory.mktemp("dynamics"), "walk")


def test_each_foot_gets_six_spheres_on_calcn_and_toes_sized_from_the_scaled_foot(
    tmp_path: Path,
) -> None:
    with opensim_log(tmp_path / "build.log"):  # not ./opensim.log beside the model
        model, contact, _ = build_model(MODEL, REDUCED)
    state = model.initSystem()
    geometry = model.getContactGeometrySet()
    scale = 1.02708  # subject01.osim's foot geometry scale
    found = contact_force_paths(model)  # read back from the processed model itself
    for side in SIDES:
        paths = contact.force_paths[side]
        assert found[side] == paths
        assert len(paths) == len(REFERENCE_SITES) == 6
        for path, site in zip(paths, REFERENCE_SITES, strict=True):
            force = osim.SmoothSphereHalfSpaceForce.safeDownCast(model.getComponent(path))
            assert force is not None and force.get_stiffness() == REDUCED.contact_stiffness_n_per_m
            sphere = osim.ContactSphere.safeDownCast(geometry.get(f"dynamics_{site.name}_{side}"))
            assert sphere.getFrame().getName() == f"{site.body}_{side}"
            location = sphere.get_location().to_numpy()
            mirror = 1 if side == "r" else -1
            assert location[0] == pytest.approx(site.location_m[0] * scale / REFERENCE_FOOT_SCALE)
            assert location[1] == pytest.approx(site.location_m[1])  # the sole's height kept
            assert location[2] == pytest.approx(
                mirror * site.location_m[2] * scale / REFERENCE_FOOT_SCALE
            )
    assert geometry.contains("dynamics_floor")
    # torque mode: no muscles, one actuator per joint coordinate, none on the pelvis
    assert model.getMuscles().getSize() == 0
    actuated = {
        osim.CoordinateActuator.safeDownCast(model.getForceSet().get(i)).get_coordinate()
        for i in range(model.getForceSet().getSize())
        if osim.CoordinateActuator.safeDownCast(model.getForceSet().get(i)) is not None
    }
    assert {"hip_flexion_r", "knee_angle_l", "ankle_angle_r", "lumbar_extension"} <= actuated
    assert not any(c.startswith("pelvis_") for c in actuated)
    assert model.getTotalMass(state) == pytest.approx(72.6, abs=0.1)


def test_config_refuses_a_bad_mode_a_reversed_window_and_the_unbuilt_muscle_mode() -> None:
    def refused(section: dict, match: str) -> None:
        with pytest.raises(ConfigError, match=match):
            RunConfig.from_dict({"dynamics": section})

    refused({"mode": "ragdoll"}, "dynamics.mode: must be one of")
    refused({"mode": "torque", "window_start_s": 1.0, "window_end_s": 0.5}, "before it starts")
    refused({"mode": "muscle"}, "'muscle' is not built yet; use 'torque'")
    refused({"window_end_s": "later"}, "dynamics.window_end_s: must be a number or 'auto'")
    refused({"mesh_intervals": 1}, "dynamics.mesh_intervals: must be >= 2")
    with pytest.raises(DynamicsError, match="muscle"):
        DynamicsConfig(mode="muscle")


def test_a_window_outside_the_kinematics_is_refused_before_solving(tmp_path: Path) -> None:
    late = DynamicsConfig(mode="torque", window_start_s=2.4, window_end_s=3.0)
    with pytest.raises(DynamicsError, match="not inside the IK"):
        track(MODEL, read_mot(IK), late, tmp_path)


@pytest.mark.slow
def test_the_solve_returns_a_typed_converged_result(outputs: DynamicsOutputs) -> None:
    result = outputs.tracking
    assert isinstance(result, TrackingResult)
    assert result.success and result.status == "Solve_Succeeded"
    assert result.iterations > 0 and result.solve_s > 0
    start, end = result.window_s
    assert start == pytest.approx(0.7, abs=TIME_GRID_S) and end == pytest.approx(
        0.9, abs=TIME_GRID_S
    )
    assert result.solution_path.exists() and result.mesh_intervals == 10
    recorded = json.loads(outputs.summary_json.read_text())
    assert recorded["status"] == result.status and recorded["iterations"] == result.iterations
    assert recorded["config"]["mesh_intervals"] == 10


@pytest.mark.slow
def test_the_grf_file_has_the_external_loads_layout_and_bodyweight_order_loads(
    outputs: DynamicsOutputs,
) -> None:
    grf = read_table(outputs.grf_mot)
    expected = [f"ground_force_{s}_{k}{a}" for s in SIDES for k in "vp" for a in "xyz"]
    expected += [f"ground_torque_{s}_{a}" for s in SIDES for a in "xyz"]
    assert list(grf.names) == expected
    steps = np.diff(grf.times)
    assert steps.min() > 0 and np.ptp(steps) < 1e-5  # a uniform rate (Hermite-Simpson mesh)
    assert np.isfinite(grf.values).all()
    right_vy, left_vy = grf.column("ground_force_r_vy"), grf.column("ground_force_l_vy")
    weight = outputs.body_weight_n
    assert (right_vy > 0.2 * weight).all()  # the right foot is in stance throughout
    total = right_vy + left_vy
    assert 0.6 * weight < total.mean() < 1.6 * weight
    # the centre of pressure lies on the floor, near the plate's (lab frame, metres)
    floor = outputs.tracking.contact.floor_height_m
    assert -0.03 < floor < 0.05  # "auto": near the lab's floor, a sphere's penetration above
    assert np.allclose(grf.column("ground_force_r_py"), floor, atol=1e-6)  # 6 decimals
    plates = read_table(PLATES)
    plate_px = np.interp(grf.times, plates.times, plates.column("ground_force_px"))
    assert np.abs(grf.column("ground_force_r_px") - plate_px).mean() < 0.08
    # about the centre of pressure only the free moment (vertical axis) is left
    loaded = right_vy > 10
    assert np.abs(grf.column("ground_torque_r_x")[loaded]).max() < 1e-6 * weight
    assert np.abs(grf.column("ground_torque_r_z")[loaded]).max() < 1e-6 * weight
    assert outputs.grf_xml.read_text().count("<ExternalForce") == 2


@pytest.mark.slow
def test_joint_moments_come_from_the_torques_and_from_inverse_dynamics(
    outputs: DynamicsOutputs,
) -> None:
    torques = read_table(outputs.moments_sto)
    inverse = read_table(outputs.id_sto)
    reference = read_table(REFERENCE_ID)  # OpenSim's ID with the lab's force plates
    body_weight_height = outputs.body_weight_n * 1.82
    for dof in ("hip_flexion_r", "knee_angle_r", "ankle_angle_r", "knee_angle_l"):
        for table in (torques, inverse):
            column = table.column(f"{dof}_moment")
            assert np.isfinite(column).all()
            truth = np.interp(table.times, reference.times, reference.column(f"{dof}_moment"))
            # loose: within 5 %BW·ht of the plates' (the full cycle's bench gets under 2)
            assert np.sqrt(np.mean((column - truth) ** 2)) < 0.05 * body_weight_height, dof


@pytest.mark.slow
def test_an_unconverged_solve_raises_a_dynamics_error_naming_the_status(tmp_path: Path) -> None:
    capped = DynamicsConfig(**{**REDUCED.__dict__, "max_iterations": 1})
    with pytest.raises(DynamicsError, match="Maximum_Iterations_Exceeded") as caught:
        track(MODEL, read_mot(IK), capped, tmp_path, "walk")
    assert isinstance(caught.value, PipelineError) and "1 iterations" in str(caught.value)
    assert not (tmp_path / "walk_solution.sto").exists()
    assert not list(tmp_path.glob("delete_this_to_stop_optimization*"))
