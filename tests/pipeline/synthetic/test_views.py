from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.markers import KEYPOINTS
from pipeline.pose.keypoint_files import read_keypoints_npz
from pipeline.pose.layouts import BODY_25
from pipeline.synthetic.trials import synthesize_trial
from pipeline.synthetic.views import fixed_pair, keypoints_2d, write_keypoint_upload
from pipeline.triangulation.dlt import triangulate


def test_both_cameras_see_the_whole_walk_and_triangulate_it_back(tmp_path: Path) -> None:
    kp = synthesize_trial("walk", 3, rate_hz=60.0, duration_s=1.5).keypoints_clean
    cams = fixed_pair()
    results = [
        read_keypoints_npz(write_keypoint_upload(kp, c, tmp_path / f"{c.name}.npz", "t"))
        for c in cams
    ]
    assert all(r.layout == BODY_25 and r.fps == 60.0 for r in results)

    shared = [k for k in KEYPOINTS if k in BODY_25.names]
    cols = [BODY_25.names.index(k) for k in shared]
    uv = np.stack([r.keypoints[:, cols] for r in results])  # (C, T, K, 3)
    for cam, view in zip(cams, uv, strict=True):
        w, h = cam.image_size
        assert (view[..., 0] > 0).all() and (view[..., 0] < w).all()
        assert (view[..., 1] > 0).all() and (view[..., 1] < h).all()

    tri = triangulate(uv[..., :2], uv[..., 2], cams)
    truth = kp.positions[:, [KEYPOINTS.index(k) for k in shared]]
    error = np.linalg.norm(tri.points - truth, axis=-1)
    wrist, elbow = shared.index("RWrist"), shared.index("RElbow")
    # All comes back but the right arm, raised early on for the cameras to sync on.
    assert np.nanmax(np.delete(error, [wrist, elbow], axis=1)) < 1e-6
    t_peak = round(0.3 * 60)
    assert abs(error[t_peak, wrist] - 0.35) < 1e-3
    assert abs(error[t_peak, elbow] - 0.175) < 1e-3
    assert error[-1, wrist] < 1e-3


def test_keypoints_body_25_lacks_are_missing() -> None:
    kp = synthesize_trial("static", 3, rate_hz=60.0).keypoints_clean
    result = keypoints_2d(kp, fixed_pair()[0], "t")
    missing = [i for i, n in enumerate(BODY_25.names) if n not in KEYPOINTS]
    assert missing
    assert (result.keypoints[:, missing, 2] == 0).all()
    assert np.isnan(result.keypoints[:, missing, :2]).all()
