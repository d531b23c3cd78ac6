"""The setup plumbing of pipeline.opensim.setup on the real Pose2Sim setups (small and fast:
no tool is run): marker-set files, fitting tasks and marker pairs to the markers a trial has,
the per-call OpenSim log, and reading the tools' output files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import opensim as osim
import pytest

from pipeline.errors import MarkerSetError, ScalingError
from pipeline.opensim.setup import (
    MARKERSETS,
    applied_marker_tasks,
    drop_absent_ik_tasks,
    drop_absent_marker_pairs,
    marker_names,
    markerset_files,
    opensim_log,
    present_markers,
    read_marker_locations,
    read_scale_factors,
    to_model_names,
    visible_markers,
)
from pipeline.trajectories import MarkerTrajectories


def _lstm_markers() -> set[str]:
    return marker_names(osim.MarkerSet(str(markerset_files("lstm").markers)))


def test_markerset_files_are_installed_and_named() -> None:
    assert MARKERSETS == ("lstm", "body25")
    for name in MARKERSETS:
        files = markerset_files(name)
        assert files.name == name
        for path in (files.model, files.markers, files.scaling_setup, files.ik_setup):
            assert path.is_file(), path
    assert markerset_files("lstm").renames == ()
    assert markerset_files("body25").renames == (("midHip", "CHip"),)
    with pytest.raises(MarkerSetError, match="'coco'.*lstm, body25"):
        markerset_files("coco")


def test_marker_names_are_renamed_and_seen_markers_found() -> None:
    pos = np.zeros((3, 3, 3))
    pos[:, 1, 0] = np.nan  # never seen
    pos[1, 2] = np.nan  # seen in some frames only
    traj = MarkerTrajectories(("midHip", "RHip", "LHip"), pos, 30.0, np.arange(3) / 30.0)
    renamed = to_model_names(traj, markerset_files("body25"))
    assert renamed.names == ("CHip", "RHip", "LHip") and renamed.positions is traj.positions
    assert to_model_names(traj, markerset_files("lstm")).names == traj.names
    assert present_markers(traj) == {"midHip", "LHip"}
    assert visible_markers(traj) == {"midHip"}


def test_ik_tasks_without_data_are_dropped_and_named() -> None:
    tool = osim.InverseKinematicsTool(str(markerset_files("lstm").ik_setup))  # owns the tasks
    tasks = tool.getIKTaskSet()
    markers = applied_marker_tasks(tasks)
    assert len(markers) == 43 and "r_knee_study" in markers
    everything = drop_absent_ik_tasks(tasks, set(markers), {"L5_S1_Flex_Ext"}, "test")
    assert everything == [] and applied_marker_tasks(tasks) == markers
    without = set(markers) - {"r_knee_study", "C7_study"}
    dropped = drop_absent_ik_tasks(tasks, without, set(), "test")
    assert sorted(dropped) == [
        "coordinate L5_S1_Flex_Ext",
        "marker C7_study",
        "marker r_knee_study",
    ]
    assert set(applied_marker_tasks(tasks)) == without
    assert not tasks.get("L5_S1_Flex_Ext").getApply()
    assert drop_absent_ik_tasks(tasks, without, set(), "again") == []  # off tasks stay off


def test_marker_pairs_without_data_are_dropped_or_refused() -> None:
    def measurements() -> osim.MeasurementSet:
        tool = osim.ScaleTool(str(markerset_files("lstm").scaling_setup))
        return tool.getModelScaler().getMeasurementSet().clone()

    every = _lstm_markers() | {"RShoulder", "LShoulder", "RHip", "LHip", "Neck", "Head", "Nose"}
    assert drop_absent_marker_pairs(measurements(), every) == []
    fewer = measurements()
    assert drop_absent_marker_pairs(fewer, every - {"r_5meta_study"}) == [
        "foot: r_calc_study-r_5meta_study"
    ]
    assert fewer.get("foot").getMarkerPairSet().getSize() > 0
    with pytest.raises(ScalingError, match="'torsoXY' has no usable marker pair.*RShoulder"):
        drop_absent_marker_pairs(measurements(), every - {"RShoulder", "LShoulder"})


def test_opensim_log_goes_to_its_file_and_restores_the_process(tmp_path: Path) -> None:
    model_file = str(markerset_files("lstm").model)
    level, cwd = osim.Logger.getLevelString(), os.getcwd()
    log = tmp_path / "logs" / "tool.log"
    with opensim_log(log, "info") as path:
        os.chdir(tmp_path)  # as the tools do
        osim.Model(model_file)  # logs at info level
    with opensim_log(log, "info", append=True):
        osim.Model(model_file)
    assert path == log and log.read_text().count("Loaded model") == 2
    assert os.getcwd() == cwd and osim.Logger.getLevelString() == level
    with opensim_log(log, "error"):  # not appending: a fresh log, and quieter
        osim.Model(model_file)
    assert "Loaded model" not in log.read_text()


def test_scale_factors_are_read_for_the_models_bodies(tmp_path: Path) -> None:
    model = osim.Model(str(markerset_files("lstm").model))
    scales = osim.ScaleSet()
    given = {"pelvis": (1.1, 1.2, 1.3), "femur_r": (0.9, 0.9, 0.9), "nobody": (2.0, 2.0, 2.0)}
    for body, f in given.items():
        s = osim.Scale()
        s.setSegmentName(body)
        s.setScaleFactors(osim.Vec3(*f))
        scales.cloneAndAppend(s)
    path = tmp_path / "factors.xml"
    scales.printToXML(str(path))
    factors = read_scale_factors(path, model)
    assert set(factors) == {"pelvis", "femur_r"}
    assert factors["pelvis"] == pytest.approx((1.1, 1.2, 1.3))


def test_marker_locations_are_read_in_the_asked_order(tmp_path: Path) -> None:
    path = tmp_path / "trial_ik_model_marker_locations.sto"
    header = "Model Marker Locations\nversion=1\nnRows=2\nnColumns=7\ninDegrees=no\nendheader\n"
    labels = "time\tA_tx\tA_ty\tA_tz\tB_tx\tB_ty\tB_tz\n"
    rows = "0.0\t1\t2\t3\t4\t5\t6\n0.1\t7\t8\t9\t10\t11\t12\n"
    path.write_text(header + labels + rows)
    xyz = read_marker_locations(path, ["B", "A"])
    assert xyz.shape == (2, 2, 3)
    assert xyz[1, 0].tolist() == [10, 11, 12] and xyz[0, 1].tolist() == [1, 2, 3]
