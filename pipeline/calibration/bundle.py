"""Bundle adjustment of camera extrinsics on 2D keypoints: the parameter layout, its exact
sparse Jacobian, and the robust solve (for :mod:`pipeline.calibration.refine`).

The unknowns are the moving cameras' rotations (Rodrigues vectors) and optical centres, and
the 3D points; the residuals are the reprojection errors (distorted px) of every confident
view of a point seen by two cameras or more, weighted by the square root of its confidence,
under a soft-L1 loss: first ``WIDE_LOSS`` times ``loss_px`` wide, so that a camera tens of
pixels off is pulled in, then ``loss_px``, so that wrong detections count little. It is
solved by ``scipy.optimize.least_squares`` (trust-region reflective, LSMR, ``x_scale="jac"``),
as aniposelib's ``bundle_adjust`` does, but with the exact sparse Jacobian (OpenCV's
``projectPoints`` derivatives; each residual depends on one camera and one point) instead of
finite differences over a ``jac_sparsity`` pattern: on the synthetic 4-camera test scene,
1.9 s against 3.6 s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import cv2
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from pipeline.camera import Camera
from pipeline.triangulation.dlt import triangulate

#: The first pass's loss scale, as a multiple of ``loss_px``.
WIDE_LOSS = 4.0
MAX_EVALUATIONS = 100


class BundleLayout:
    """The parameter layout: per free camera a rotation vector and a centre (3 + 3); the
    scale camera's centre as two offsets on its sphere about the reference (3 + 2); fixed
    cameras none; then the points (3 each). ``scale`` None: two cameras or more are fixed,
    and they fix the scale."""

    def __init__(
        self, cameras: Sequence[Camera], reference: int, scale: int | None, fixed: set[int]
    ) -> None:
        self.cameras = list(cameras)
        self.reference, self.scale = reference, scale
        self.fixed = frozenset(fixed | {reference})
        arm = np.eye(3)[0]  # no scale camera: unused
        if scale is not None:
            arm = cameras[scale].centre_m - cameras[reference].centre_m
        self.radius = float(np.linalg.norm(arm))
        self.axis = arm / self.radius
        # Two directions orthogonal to the baseline, for the scale camera's offsets.
        helper = np.eye(3)[int(np.argmin(np.abs(self.axis)))]
        e1 = np.cross(self.axis, helper)
        e1 /= np.linalg.norm(e1)
        self.tangent = np.stack([e1, np.cross(self.axis, e1)])
        self.offsets: list[int] = []  # first parameter of each camera
        n = 0
        for c in range(len(cameras)):
            self.offsets.append(n)
            n += self.width(c)
        self.n_camera_params = n

    def width(self, c: int) -> int:
        return 0 if c in self.fixed else (5 if c == self.scale else 6)

    def initial(self) -> np.ndarray:
        out = [np.zeros(0)]
        for c, cam in enumerate(self.cameras):
            if c in self.fixed:
                continue
            rvec = cv2.Rodrigues(cam.R)[0].ravel()
            out.append(np.r_[rvec, np.zeros(2)] if c == self.scale else np.r_[rvec, cam.centre_m])
        return np.concatenate(out)

    def prior_weights(self, loss_px: float, prior_m: float, prior_rad: float) -> np.ndarray:
        """``(n_camera_params,)`` the weights of the prior that keeps each camera near its
        calibration, in px per unit: a camera ``prior_m`` or ``prior_rad`` away costs as much
        as one view ``loss_px`` off (the scale camera's offsets are radians of its sphere)."""
        out = []
        for c in range(len(self.cameras)):
            if c in self.fixed:
                continue
            move = [self.radius / prior_m] * 2 if c == self.scale else [1.0 / prior_m] * 3
            out += [1.0 / prior_rad] * 3 + move
        return loss_px * np.asarray(out)

    def _centre(self, c: int, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera ``c``'s centre ``(3,)`` and its derivative ``(3, width - 3)``."""
        if c != self.scale:
            return p[3:6], np.eye(3)
        a = self.axis + p[3:5] @ self.tangent
        norm = float(np.linalg.norm(a))
        u = a / norm
        centre = self.cameras[self.reference].centre_m + self.radius * u
        return centre, self.radius / norm * (np.eye(3) - np.outer(u, u)) @ self.tangent.T

    def project(
        self, x: np.ndarray, c: int, points: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Camera ``c``'s distorted px ``(n, 2)`` of ``points`` ``(n, 3)``, and their
        derivatives by its parameters ``(n, 2, width)`` and by the points ``(n, 2, 3)``."""
        cam = self.cameras[c]
        if c in self.fixed:
            rvec, t, R = cv2.Rodrigues(cam.R)[0].ravel(), cam.t, cam.R
        else:
            p = x[self.offsets[c] : self.offsets[c] + self.width(c)]
            rvec = p[:3]
            R, dR = cv2.Rodrigues(rvec)
            centre, dcentre = self._centre(c, p)
            t = -R @ centre
        uv, jac = cv2.projectPoints(points, rvec, t, cam.K, cam.dist)
        n = len(points)
        jac = jac.reshape(n, 2, -1)
        j_t = jac[..., 3:6]
        d_points = j_t @ R
        if c in self.fixed:
            return uv.reshape(n, 2), np.zeros((n, 2, 0)), d_points
        # t = -R(rvec) @ centre: the rotation moves t too.
        dt_drvec = -np.einsum("kij,j->ik", dR.reshape(3, 3, 3), centre)
        d_rvec = jac[..., 0:3] + j_t @ dt_drvec
        d_centre = -(j_t @ R) @ dcentre
        return uv.reshape(n, 2), np.concatenate([d_rvec, d_centre], axis=2), d_points

    def refined(self, x: np.ndarray) -> list[Camera]:
        """The cameras of ``x``; fixed ones as they were, bit for bit."""
        out = []
        for c, cam in enumerate(self.cameras):
            if c not in self.fixed:
                p = x[self.offsets[c] : self.offsets[c] + self.width(c)]
                R = cv2.Rodrigues(p[:3])[0]
                cam = cam.with_extrinsics(R, -R @ self._centre(c, p)[0])
            out.append(cam)
        return out


def observations(
    kp: np.ndarray, cameras: Sequence[Camera], min_confidence: float, threshold_px: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(C, F, K, 3)`` -> camera index ``(M,)``, point index ``(M,)``, observed px and
    weight ``(M, 3)``, and the initial points ``(N, 3)``, triangulated with
    ``threshold_px`` view rejection so that one bad camera does not drag them."""
    C, F, K, _ = kp.shape
    tri = triangulate(kp[..., :2], kp[..., 2], cameras, min_confidence, threshold_px)
    points = tri.points.reshape(F * K, 3)
    seen = np.all(np.isfinite(kp[..., :2]), axis=-1) & (kp[..., 2] >= min_confidence)
    seen = seen.reshape(C, F * K) & np.all(np.isfinite(points), axis=1)[None]
    seen &= seen.sum(axis=0)[None] >= 2
    keep = np.flatnonzero(seen.any(axis=0))
    index = np.full(F * K, -1)
    index[keep] = np.arange(keep.size)
    cam_idx, pt = np.nonzero(seen)
    uv = kp[..., :2].reshape(C, F * K, 2)[cam_idx, pt]
    weight = np.sqrt(np.clip(kp[..., 2].reshape(C, F * K)[cam_idx, pt], 0.0, 1.0))
    return cam_idx, index[pt], np.c_[uv, weight], points[keep]


def objective(
    problem: BundleLayout,
    cam_idx: np.ndarray,
    pt_idx: np.ndarray,
    obs: np.ndarray,
    n_points: int,
    prior: np.ndarray,
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], csr_matrix]]:
    """The residuals ``x -> (2 M + n_camera_params,)`` px (the views', then the prior's) and
    their sparse Jacobian, over ``x`` = camera parameters then points; ``prior``
    ``(n_camera_params,)``: :meth:`BundleLayout.prior_weights`."""
    C, N, M = len(problem.cameras), n_points, len(cam_idx)
    nc = problem.n_camera_params
    by_cam = [np.flatnonzero(cam_idx == c) for c in range(C)]
    weight = obs[:, 2:3]
    start = problem.initial()

    def residuals(x: np.ndarray) -> np.ndarray:
        pts = x[nc:].reshape(N, 3)
        out = np.empty((M, 2))
        for c in range(C):
            if by_cam[c].size:  # a fixed camera may see nothing
                out[by_cam[c]] = problem.project(x, c, pts[pt_idx[by_cam[c]]])[0]
        return np.r_[((out - obs[:, :2]) * weight).ravel(), prior * (x[:nc] - start)]

    def jacobian(x: np.ndarray) -> csr_matrix:
        pts = x[nc:].reshape(N, 3)
        data, row_ix, col_ix = [], [], []
        for c in range(C):
            rows = by_cam[c]
            if not rows.size:
                continue
            _, d_cam, d_pts = problem.project(x, c, pts[pt_idx[rows]])
            w = weight[rows][:, :, None]
            r2 = np.stack([2 * rows, 2 * rows + 1], axis=1)[:, :, None]  # (n, 2, 1)
            width = problem.width(c)
            if width:
                cols = problem.offsets[c] + np.arange(width)
                data.append((d_cam * w).ravel())
                row_ix.append(np.broadcast_to(r2, d_cam.shape).ravel())
                col_ix.append(np.broadcast_to(cols, d_cam.shape).ravel())
            pcols = (nc + 3 * pt_idx[rows])[:, None, None] + np.arange(3)
            data.append((d_pts * w).ravel())
            row_ix.append(np.broadcast_to(r2, d_pts.shape).ravel())
            col_ix.append(np.broadcast_to(pcols, d_pts.shape).ravel())
        data.append(prior)
        row_ix.append(2 * M + np.arange(nc))
        col_ix.append(np.arange(nc))
        shape = (2 * M + nc, nc + 3 * N)
        return coo_matrix(
            (np.concatenate(data), (np.concatenate(row_ix), np.concatenate(col_ix))), shape
        ).tocsr()

    return residuals, jacobian


def solve(
    problem: BundleLayout,
    cam_idx: np.ndarray,
    pt_idx: np.ndarray,
    obs: np.ndarray,
    points: np.ndarray,
    loss_px: float,
    prior: np.ndarray,
) -> np.ndarray:
    """Two passes of robust bundle adjustment (the module docstring) from the calibration and
    ``points`` ``(N, 3)`` -> the camera parameters."""
    # Here, not on top: scipy.optimize costs every `process` 0.2 s, and refinement is off
    # by default.
    from scipy.optimize import least_squares

    residuals, jacobian = objective(problem, cam_idx, pt_idx, obs, len(points), prior)
    x = np.r_[problem.initial(), points.ravel()]
    for scale in (WIDE_LOSS * loss_px, loss_px):
        fit = least_squares(
            residuals,
            x,
            jac=jacobian,
            loss="soft_l1",
            f_scale=scale,
            x_scale="jac",
            method="trf",
            tr_solver="lsmr",
            max_nfev=MAX_EVALUATIONS,
            ftol=1e-6,
        )
        x = fit.x
    return x[: problem.n_camera_params]
