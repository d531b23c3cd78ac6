"""Trust flags: a camera that stands out, frames short of views, poorly observed DOFs."""

from __future__ import annotations

import numpy as np

from pipeline.uncertainty.flags import camera_flags, dof_note, few_view_frames, trust_summary

NAMES = ("cam0", "cam1", "cam2", "cam3")


def test_a_camera_whose_leave_out_moves_the_angles_is_flagged_with_the_fix() -> None:
    effect = {"cam0": 0.5, "cam1": 0.6, "cam2": 4.0, "cam3": 0.4}
    residual = dict.fromkeys(NAMES, 2.0)
    used = dict.fromkeys(NAMES, 1.0)
    flags = camera_flags(NAMES, effect, residual, used)
    assert [f["camera"] for f in flags] == ["cam2"]
    assert "4.0 deg" in flags[0]["message"] and "selection.cameras" in flags[0]["message"]
    # The same spread among all cameras, or one under the floor, is nothing to report.
    assert camera_flags(NAMES, dict.fromkeys(NAMES, 3.0), residual, used) == []
    assert camera_flags(NAMES, {**effect, "cam2": 1.9}, residual, used) == []


def test_a_camera_reprojecting_far_worse_or_mostly_rejected_is_flagged() -> None:
    effect: dict[str, float] = {}
    flags = camera_flags(
        NAMES,
        effect,
        {"cam0": 2.0, "cam1": 9.0, "cam2": 2.2, "cam3": 1.9},
        {"cam0": 1.0, "cam1": 1.0, "cam2": 0.06, "cam3": 1.0},
    )
    assert {f["camera"]: f["reason"] for f in flags} == {"cam1": "camera", "cam2": "camera"}
    assert "9.0 px" in flags[0]["message"] and "6%" in flags[1]["message"]


def test_frames_with_fewer_than_two_good_views_are_marked() -> None:
    views = np.ones((3, 20, 10, 3))
    views[1:, 5:9, :, 2] = 0.0  # two of three cameras lose the subject for 4 frames
    runs, flag = few_view_frames(views, 0.2, 60.0)
    assert runs == [(5, 9)] and flag is not None and "4 frame(s)" in flag["message"]
    assert few_view_frames(np.ones((3, 20, 10, 3)), 0.2, 60.0) == ([], None)


def test_poorly_observed_dofs_and_the_api_summary() -> None:
    assert dof_note([], 5.0) is None
    note = dof_note(["hip_rotation_r"], 5.0)
    assert note is not None and note.startswith("hip_rotation_r: stated 1-sigma above 5 deg")
    result = {
        "mode": "auto",
        "flagged": False,
        "flags": [],
        "poorly_observed": ["hip_rotation_r"],
        "dofs": {
            "hip_rotation_r": {"sigma_deg": 6.01234, "bound95_deg": 12.5, "poorly_observed": True}
        },
        "calibration": "fit-1",
    }
    summary = trust_summary(result)
    assert summary is not None and summary["flagged"] is False
    assert summary["poorly_observed"] == ["hip_rotation_r"]
    assert summary["dofs"]["hip_rotation_r"] == {
        "sigma_deg": 6.012,
        "bound95_deg": 12.5,
        "poorly_observed": True,
    }
    assert trust_summary({"mode": "off"}) is None
