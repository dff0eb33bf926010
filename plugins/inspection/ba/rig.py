"""Stereo-rig bundle adjustment: camera poses as corrections to the kinematic priors, plus 3D points.

Each stereo pair contributes one 6-DoF correction ``delta = (omega, tau)`` in its left
camera's optical frame: ``R = R_prior Exp(omega)``, ``centre = c_prior + R_prior tau``.
The prior residual ``(omega / sigma_rot, tau / sigma_trans)`` keeps each pose near
its kinematic value and fixes the gauge; reprojection residuals of both cameras
(intrinsics and baseline fixed) are divided by the pixel sigma and pass through a
Huber loss. Solved with :func:`.schur.solve_lm` (analytic Jacobians); step 1 of the
two-step scheme runs the same problem over a subset of the points.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import Transform
from earthcut.model.messages import CameraIntrinsics

from ..base import PoseSigma
from ..observations import Observations
from .camera import pixel_jacobian, pixels, stack_poses, to_camera
from .rotation import exp_so3, right_jacobian
from .schur import Linearization, LMOptions, SchurStructure, solve_lm

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class RigProblem:
    """A sweep's bundle-adjustment problem: intrinsics, baseline, pose priors, observations, initial points."""

    intrinsics: CameraIntrinsics
    baseline: float
    priors: Sequence[Transform]  # kinematic left-camera poses, one per stereo pair
    observations: Observations
    points: FloatArray  # (P, 3) initial site points
    pose_sigma: PoseSigma
    pixel_sigma: float = 0.5


@dataclass
class BAResult:
    """Refined poses and points and how the solve went.

    Costs are half the summed Huber loss of the whitened reprojection residuals plus
    half the squared prior residuals (half the sum of squares while every residual is
    inside the threshold), over the points that took part. ``residual_px`` and
    ``inlier`` cover every observation of the problem (NaN / False for points that
    have no finite position).
    """

    poses: list[Transform]
    points: FloatArray
    initial_cost: float
    final_cost: float
    iterations: int
    time_s: float
    inlier: NDArray[np.bool_]
    residual_px: FloatArray
    termination: str = ""


def corrected_poses(priors: Sequence[Transform], deltas: FloatArray) -> list[Transform]:
    """``prior o Exp(delta)`` per pair: ``R_prior Exp(omega)``, ``c_prior + R_prior tau``."""
    rot, centre = stack_poses(priors)
    new_rot, new_centre = _apply(rot, centre, deltas)
    return [Transform(r, c) for r, c in zip(new_rot, new_centre)]


def _apply(rot: FloatArray, centre: FloatArray, deltas: FloatArray) -> tuple[FloatArray, FloatArray]:
    return rot @ exp_so3(deltas[:, :3]), centre + np.einsum("nij,nj->ni", rot, deltas[:, 3:])


def reprojection_px(intrinsics: CameraIntrinsics, baseline: float, poses: Sequence[Transform] | Transform,
                    observations: Observations, points: FloatArray) -> FloatArray:
    """Pixel residual norm of every observation (NaN where the point is not finite)."""
    rot, centre = stack_poses(poses)
    o = observations
    xs = to_camera(rot, centre, o.frame, o.side, baseline, np.asarray(points, dtype=float)[o.point])
    return np.linalg.norm(pixels(intrinsics, xs) - o.uv, axis=1)


class RigBlockProblem:
    """The rig problem over a set of observations as a block problem (camera blocks of 6)."""

    def __init__(self, problem: RigProblem, observations: Observations):
        self.k = problem.intrinsics
        self.baseline = float(problem.baseline)
        self.rot, self.centre = stack_poses(problem.priors)
        self.o = observations
        self.inv_pixel = 1.0 / float(problem.pixel_sigma)
        s = problem.pose_sigma
        self.inv_sigma = np.array([1.0 / s.rotation] * 3 + [1.0 / s.translation] * 3)

    def _camera_points(self, deltas: FloatArray, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        rot, centre = _apply(self.rot, self.centre, deltas)
        o = self.o
        return to_camera(rot, centre, o.frame, o.side, self.baseline, points[o.point]), rot, centre

    def evaluate(self, deltas: FloatArray, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        xs, _, _ = self._camera_points(deltas, points)
        return (pixels(self.k, xs) - self.o.uv) * self.inv_pixel, deltas * self.inv_sigma

    def linearize(self, deltas: FloatArray, points: FloatArray) -> Linearization:
        xs, rot, _ = self._camera_points(deltas, points)
        frame = self.o.frame
        left = xs.copy()
        left[:, 0] += self.baseline * self.o.side  # the point in the left camera's frame
        jpix = pixel_jacobian(self.k, xs) * self.inv_pixel
        e_t = np.swapaxes(exp_so3(deltas[:, :3]), 1, 2)
        jc = np.empty((xs.shape[0], 2, 6))
        # d x_left / d omega = [x_left]x Jr(omega), and a [q]x = (a x q)^T row by row
        jc[:, :, :3] = np.cross(jpix, left[:, None, :]) @ right_jacobian(deltas[:, :3])[frame]
        jc[:, :, 3:] = -jpix @ e_t[frame]  # d x / d tau = -Exp(omega)^T
        jp = jpix @ np.swapaxes(rot, 1, 2)[frame]  # d x / d X = R^T
        r = (pixels(self.k, xs) - self.o.uv) * self.inv_pixel
        n = deltas.shape[0]
        prior_jac = np.broadcast_to(np.diag(self.inv_sigma), (n, 6, 6))
        return Linearization(r, jc, jp, deltas * self.inv_sigma, prior_jac)


def adjust_poses(problem: RigProblem, points: NDArray[np.int64] | None, *, huber_px: float | None = 2.0,
                 max_iterations: int = 30, function_tolerance: float = 1e-5) -> BAResult:
    """Step 1 of the two-step BA: all poses with the chosen points (None: every point, i.e. full BA).

    Points without a finite initial position or with fewer than two observations do
    not take part; they, and the points not chosen, are returned at their input.
    ``huber_px`` is the Huber threshold on the pixel residual norm (None: plain least
    squares). The start is good (kinematic poses, triangulated points), so the
    damping starts small: the weakly observed common motion the priors pin would
    otherwise crawl for several iterations.
    """
    start = time.perf_counter()
    obs = problem.observations
    init = np.asarray(problem.points, dtype=float)
    usable = np.all(np.isfinite(init), axis=1) & (obs.counts() >= 2)
    chosen = np.flatnonzero(usable) if points is None else np.unique(np.asarray(points, dtype=np.int64))
    chosen = chosen[usable[chosen]]
    sub, _ = obs.of_points(chosen)
    block = RigBlockProblem(problem, sub)
    structure = SchurStructure(sub.frame, sub.point, obs.n_frames, int(chosen.size))
    huber = None if huber_px is None else float(huber_px) / float(problem.pixel_sigma)
    options = LMOptions(max_iterations=max_iterations, function_tolerance=function_tolerance, initial_lambda=1e-6,
                        huber=huber)
    out = solve_lm(block, structure, np.zeros((obs.n_frames, 6)), init[chosen], options)
    poses = corrected_poses(problem.priors, out.cameras)
    refined = init.copy()
    refined[chosen] = out.points
    residual = reprojection_px(problem.intrinsics, problem.baseline, poses, obs, refined)
    threshold = np.inf if huber_px is None else float(huber_px)
    return BAResult(poses, refined, out.initial_cost, out.final_cost, out.iterations,
                    time.perf_counter() - start, np.isfinite(residual) & (residual <= threshold), residual,
                    out.termination)


def full_ba(problem: RigProblem, *, huber_px: float | None = 2.0, max_iterations: int = 30,
            function_tolerance: float = 1e-5) -> BAResult:
    """Joint refinement of every pose and every (usable) point."""
    return adjust_poses(problem, None, huber_px=huber_px, max_iterations=max_iterations,
                        function_tolerance=function_tolerance)


__all__ = ["BAResult", "RigBlockProblem", "RigProblem", "adjust_poses", "corrected_poses", "full_ba",
           "reprojection_px"]
