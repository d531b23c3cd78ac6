"""Keypoint uploads end to end: an NPZ and a zipped OpenPose JSON folder go in over HTTP, are
stored as what they are, and the worker's own reading (`load_run_context`, then the pose and
triangulation steps its tasks run) turns them into 3D keypoints."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.camera import cameras_to_dict
from pipeline.io.trc import read_trc
from pipeline.markers import KEYPOINTS
from pipeline.outputs import trial_dir
from pipeline.pose.keypoint_files import write_keypoints_npz
from pipeline.pose.layouts import HALPE_26
from pipeline.pose.result import PoseResult
from pipeline.run import process
from pipeline.run.pose_step import step_pose
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import fixed_pair, keypoints_2d
from services.db.engine import session_scope
from services.storage import LocalArtifactStore
from services.worker.context import load_run_context
from tests.services.api.factory import API, Account, Api

pytestmark = pytest.mark.slow


def _as_halpe(result: PoseResult) -> np.ndarray:
    """The projected keypoints in HALPE-26, as an RTMPose exporter writes them."""
    out = np.zeros((result.n_frames, HALPE_26.n_keypoints, 3))
    for name in KEYPOINTS:
        if name in HALPE_26.names and name in result.layout.names:
            out[:, HALPE_26.names.index(name)] = result.keypoints[
                :, result.layout.names.index(name)
            ]
    return np.nan_to_num(out)  # OpenPose JSON writes a missing keypoint as 0, 0, 0


def _json_zip(kp: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for t, frame in enumerate(kp):
            doc = {"version": 1.3, "people": [{"pose_keypoints_2d": frame.ravel().tolist()}]}
            zf.writestr(f"walk_cam1_json/walk_cam1.{t:05d}.json", json.dumps(doc))
    return buffer.getvalue()


def test_npz_and_json_zip_uploads_are_processed(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str, tmp_path: Path
) -> None:
    cams = fixed_pair()
    truth = synthesize_trial("walk", 3, rate_hz=60.0, duration_s=1.0)
    views = [keypoints_2d(truth.keypoints_clean, cam, "synthetic") for cam in cams]
    write_keypoints_npz(tmp_path / "cam0.npz", views[0])
    session = api.session(alice, calibration=cameras_to_dict(cams))
    trial = api.trial(alice, session["id"])
    npz = api.ok(
        api.upload(
            alice, trial["id"], "cam0", (tmp_path / "cam0.npz").read_bytes(), filename="cam0.npz"
        ),
        201,
    )
    zipped = api.ok(
        api.upload(
            alice, trial["id"], "cam1", _json_zip(_as_halpe(views[1])), filename="cam1_json.zip"
        ),
        201,
    )
    n = truth.keypoints_clean.n_frames
    assert (npz["frame_count"], npz["fps"]) == (n, 60.0)
    assert (zipped["frame_count"], zipped["fps"]) == (n, None)
    body = {"selection": {"cameras": ["cam0", "cam1"]}}
    run = api.ok(
        api.client.post(f"{API}/trials/{trial['id']}/process", json=body, headers=alice.headers),
        202,
    )

    with session_scope(database_url) as db:
        ctx = load_run_context(db, store, run["id"])
    assert {c: p.suffix for c, p in ctx.trial.sources.items()} == {"cam0": ".npz", "cam1": ".zip"}
    poses = [step_pose(ctx.session, ctx.trial, c, ctx.out, ctx.config) for c in ctx.cameras]
    assert [(p["layout"], p["frames"]) for p in poses] == [("body-25", n), ("halpe-26", n)]
    # The zip carries no frame rate: the triangulation takes the NPZ's (the first camera's).
    tri = process.step_triangulation(ctx.session, ctx.trial, ctx.out, ctx.config)
    assert tri["fps"] == 60.0 and tri["reprojection_px"]["mean"] < 1.0
    got = read_trc(trial_dir(ctx.out, ctx.trial) / "keypoints.trc")
    lag = tri["first_frame"]["cam0"]
    knee = KEYPOINTS.index("RKnee")
    want = truth.keypoints_clean.positions[lag : lag + got.n_frames, knee]
    err = np.linalg.norm(got.positions[:, knee] - want, axis=1)
    assert np.nanmedian(err) < 0.01  # metres


def test_swapped_cameras_are_named_in_the_triangulation_report(
    api: Api, alice: Account, store: LocalArtifactStore, database_url: str, tmp_path: Path
) -> None:
    """Issue 27: each camera's keypoints uploaded as the other's ended `done`, reprojecting
    far worse than normal, with no warning."""
    cams = fixed_pair()
    truth = synthesize_trial("walk", 4, rate_hz=60.0, duration_s=1.0)
    session = api.session(alice, calibration=cameras_to_dict(cams))
    trial = api.trial(alice, session["id"])
    for cam, other in zip(cams, cams[::-1], strict=True):
        path = tmp_path / f"{other.name}.npz"
        write_keypoints_npz(path, keypoints_2d(truth.keypoints_clean, other, "synthetic"))
        api.ok(api.upload(alice, trial["id"], cam.name, path.read_bytes(), filename=path.name), 201)
    run = api.ok(
        api.client.post(f"{API}/trials/{trial['id']}/process", json={}, headers=alice.headers), 202
    )
    with session_scope(database_url) as db:
        ctx = load_run_context(db, store, run["id"])
    for camera in ctx.cameras:
        step_pose(ctx.session, ctx.trial, camera, ctx.out, ctx.config)
    tri = process.step_triangulation(ctx.session, ctx.trial, ctx.out, ctx.config)
    assert sorted(tri["swapped_cameras"]["cameras"]) == ["cam0", "cam1"]
    (warning,) = [w for w in tri["warnings"] if "look swapped" in w]
    assert warning.startswith("cameras cam0 and cam1 look swapped")
    assert tri["swapped_cameras"]["swapped_px"] < 0.1 < tri["swapped_cameras"]["as_named_px"]
