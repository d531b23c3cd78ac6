"""The bundle adjustment's exact Jacobian against finite differences, for each kind of camera
(fixed, free, and the scale camera on its sphere), with the prior rows."""

import numpy as np

from pipeline.calibration.bundle import BundleLayout, objective, observations
from pipeline.synthetic.rig import virtual_rig
from pipeline.synthetic.trials import synthesize_trial


def test_the_jacobian_is_the_residuals_derivative() -> None:
    cameras = list(virtual_rig(3, 3, (1920, 1080)).cameras)
    truth = synthesize_trial("walk", 3, duration_s=0.3).keypoints_clean.positions
    T, K, _ = truth.shape
    rng = np.random.default_rng(1)
    kp = np.stack(
        [
            np.concatenate(
                [
                    c.project(truth.reshape(-1, 3)).reshape(T, K, 2) + rng.normal(0, 2, (T, K, 2)),
                    rng.uniform(0.5, 1.0, (T, K, 1)),
                ],
                axis=-1,
            )
            for c in cameras
        ]
    )
    cam_idx, pt_idx, obs, points = observations(kp, cameras, 0.2, 15.0)
    layout = BundleLayout(cameras, reference=0, scale=1, fixed=set())
    assert [layout.width(c) for c in range(3)] == [0, 5, 6]
    prior = layout.prior_weights(3.0, 0.02, np.radians(1.0))
    residuals, jacobian = objective(layout, cam_idx, pt_idx, obs, len(points), prior)
    x = np.r_[layout.initial(), points.ravel()]
    x[: layout.n_camera_params] += rng.normal(0, 0.01, layout.n_camera_params)  # off the start
    exact = jacobian(x).toarray()
    step = 1e-6
    numeric = np.stack(
        [(residuals(x + step * e) - residuals(x - step * e)) / (2 * step) for e in np.eye(len(x))],
        axis=1,
    )
    assert exact.shape == numeric.shape == (2 * len(cam_idx) + 11, 11 + 3 * len(points))
    assert np.abs(exact - numeric).max() < 1e-4 * np.abs(numeric).max()
    assert np.abs(residuals(np.r_[layout.initial(), points.ravel()])[-11:]).max() == 0.0
