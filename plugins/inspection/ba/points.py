"""Step 2 of the two-step BA: every point refined on its own with the poses held fixed.

With the poses fixed the points are independent, so each one is a 3-parameter
robust least-squares problem. All of them are solved at once: per-observation
Jacobians, per-point 3x3 normal equations accumulated with sparse summing matrices,
batched 3x3 inverses, and a Levenberg-Marquardt damping kept per point (a step is
taken only where it lowers that point's cost). No Python loop over points.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

from ..observations import Observations
from .camera import pixel_jacobian, pixels, stack_poses, to_camera
from .robust import huber_rho, huber_weights
from .schur import inverse_sym3, summing_matrix

FloatArray = NDArray[np.float64]


def refine_points(intrinsics: CameraIntrinsics, baseline: float, poses: Sequence[Transform] | Transform,
                  observations: Observations, points: FloatArray, *, huber_px: float | None = 2.0,
                  iterations: int = 5) -> tuple[FloatArray, FloatArray]:
    """Refined points ``(P, 3)`` and each point's RMS reprojection error over all its observations [px].

    Points with fewer than two observations or no finite start are returned as given,
    with RMS NaN. ``huber_px`` is the Huber threshold on the pixel residual norm.
    """
    rot, centre = stack_poses(poses)
    o = observations
    x = np.array(points, dtype=float)
    n = o.n_points
    counts = o.counts()
    active = (counts >= 2) & np.all(np.isfinite(x), axis=1)
    keep = active[o.point]
    frame, side, point, uv = o.frame[keep], o.side[keep], o.point[keep], o.uv[keep]
    to_point = summing_matrix(point, n)
    lam = np.full(n, 1e-3)

    def residuals(at: FloatArray) -> tuple[FloatArray, FloatArray]:
        xs = to_camera(rot, centre, frame, side, baseline, at[point])
        return pixels(intrinsics, xs) - uv, xs

    def point_cost(r: FloatArray) -> FloatArray:
        return to_point @ huber_rho(np.einsum("mi,mi->m", r, r), huber_px)

    r, xs = residuals(x)
    cost = point_cost(r)
    rt = np.swapaxes(rot, 1, 2)
    for _ in range(iterations):
        jac = pixel_jacobian(intrinsics, xs) @ rt[frame]  # (M, 2, 3)
        w = huber_weights(np.einsum("mi,mi->m", r, r), huber_px)
        jw = jac * w[:, None, None]
        v = (to_point @ np.einsum("mki,mkj->mij", jw, jac).reshape(-1, 9)).reshape(n, 3, 3)
        g = to_point @ np.einsum("mki,mk->mi", jw, r)
        diag = np.clip(np.diagonal(v, axis1=1, axis2=2), 1e-9, None)
        damped = v + (lam[:, None] * diag)[:, :, None] * np.eye(3)
        step = -np.einsum("pij,pj->pi", inverse_sym3(damped), g)
        step[~active] = 0.0
        trial = x + step
        r_new, xs_new = residuals(trial)
        cost_new = point_cost(r_new)
        better = active & (cost_new < cost)
        x[better] = trial[better]
        cost = np.where(better, cost_new, cost)
        lam = np.where(better, lam * 0.3, lam * 10.0)
        obs_better = better[point]
        r[obs_better], xs[obs_better] = r_new[obs_better], xs_new[obs_better]
    rms = np.full(n, np.nan)
    sq = to_point @ np.einsum("mi,mi->m", r, r)
    rms[active] = np.sqrt(sq[active] / counts[active])
    return x, rms


__all__ = ["refine_points"]
