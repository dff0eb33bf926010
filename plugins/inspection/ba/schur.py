"""Levenberg-Marquardt for camera-and-point problems, solved through the Schur complement on the points.

A *block problem* has ``C`` camera blocks of ``c`` parameters, ``P`` point blocks of 3
and ``M`` observations, each a 2-vector residual depending on one camera and one
point, plus optional per-camera prior residuals. Its normal equations
``[[U, W], [W^T, V]]`` have a block-diagonal ``V`` (points never share a residual), so
the points are eliminated with batched 3x3 inverses and only the small reduced
camera system ``S = U - W V^-1 W^T`` (``Cc x Cc``, dense: tens of cameras) is
factorised. Everything per observation, edge or point is accumulated with sparse
"summing" matrices built once (no Python loops over observations or points).

Damping is Marquardt's (``lambda * diag``, clamped like Ceres) with Nielsen's update
of ``lambda`` from the gain ratio; a Huber loss enters as IRLS weights.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg
import scipy.sparse
from numpy.typing import NDArray

from .robust import huber_rho, huber_weights

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]



@dataclass
class Linearization:
    """Whitened residuals and their Jacobians at one estimate."""

    residuals: FloatArray  # (M, 2)
    jac_camera: FloatArray  # (M, 2, c)
    jac_point: FloatArray  # (M, 2, 3)
    prior_residuals: FloatArray | None = None  # (C, k)
    prior_jacobian: FloatArray | None = None  # (C, k, c)


class BlockProblem(Protocol):
    """What the solver needs from a problem: residuals and Jacobians at given parameters."""

    def evaluate(self, cameras: FloatArray, points: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        """Observation residuals ``(M, 2)`` and camera prior residuals ``(C, k)`` (or None)."""
        ...

    def linearize(self, cameras: FloatArray, points: FloatArray) -> Linearization:
        """Residuals and analytic Jacobians."""
        ...


@dataclass(frozen=True)
class LMOptions:
    """Stopping rules and the robust threshold (whitened units; None = plain least squares)."""

    max_iterations: int = 50
    function_tolerance: float = 1e-6  # stop when an accepted step lowers the cost by less than this share
    gradient_tolerance: float = 1e-10  # stop when max |gradient| is below this
    parameter_tolerance: float = 1e-8  # stop when |step| <= tol (|x| + tol)
    initial_lambda: float = 1e-4
    huber: float | None = None


@dataclass
class LMResult:
    """The solution and how the solver got there (costs are half the summed robust loss)."""

    cameras: FloatArray
    points: FloatArray
    initial_cost: float
    final_cost: float
    iterations: int  # steps tried (accepted and rejected)
    accepted: int
    time_s: float
    termination: str


def summing_matrix(index: IntArray, n: int) -> scipy.sparse.csr_matrix:
    """``(n, len(index))`` 0/1 matrix ``A`` with ``A @ X`` summing the rows of ``X`` by ``index``."""
    m = index.shape[0]
    return scipy.sparse.csr_matrix((np.ones(m), (index, np.arange(m))), shape=(n, m))


def inverse_sym3(a: FloatArray) -> FloatArray:
    """Inverses of symmetric 3x3 matrices ``(N, 3, 3)`` by the adjugate (faster than a batched LU)."""
    a00, a01, a02 = a[:, 0, 0], a[:, 0, 1], a[:, 0, 2]
    a11, a12, a22 = a[:, 1, 1], a[:, 1, 2], a[:, 2, 2]
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    inv_det = 1.0 / np.where(det == 0.0, 1e-300, det)
    out = np.empty_like(a)
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = c00, c01, c02
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = c01, c11, c12
    out[:, 2, 0], out[:, 2, 1], out[:, 2, 2] = c02, c12, c22
    return out * inv_det[:, None, None]


class SchurStructure:
    """The sparsity of one problem, computed once: edges (camera-point links), their pairs, summing matrices."""

    def __init__(self, camera_of: IntArray, point_of: IntArray, n_cameras: int, n_points: int):
        camera_of = np.asarray(camera_of, dtype=np.int64)
        point_of = np.asarray(point_of, dtype=np.int64)
        self.n_cameras, self.n_points = n_cameras, n_points
        self.camera_of, self.point_of = camera_of, point_of
        keys, obs_edge = np.unique(camera_of * n_points + point_of, return_inverse=True)
        self.edge_camera, self.edge_point = keys // n_points, keys % n_points
        n_edges = keys.shape[0]
        self.to_camera = summing_matrix(camera_of, n_cameras)
        self.to_point = summing_matrix(point_of, n_points)
        obs_edge = obs_edge.ravel()
        # observation -> edge: a plain gather when every camera sees each point once (BAL), else a sum
        unique = n_edges == camera_of.shape[0]
        self.edge_obs = np.argsort(obs_edge, kind="stable") if unique else None
        self.to_edge = None if unique else summing_matrix(obs_edge, n_edges)
        self.camera_order = np.argsort(camera_of, kind="stable")
        bounds = np.cumsum(np.bincount(camera_of, minlength=n_cameras))
        self.camera_bounds = np.r_[0, bounds].astype(np.int64)
        self.edge_to_camera = summing_matrix(self.edge_camera, n_cameras)
        self.edge_to_point = summing_matrix(self.edge_point, n_points)
        # every pair of edges on one point with camera(first) <= camera(second), grouped by camera pair:
        # block (i, j) of W V^-1 W^T is one small matrix product over the points cameras i and j share
        order = np.argsort(self.edge_point, kind="stable")
        counts = np.bincount(self.edge_point, minlength=n_points)
        starts = np.cumsum(counts) - counts
        repeat = counts[self.edge_point]
        first = np.repeat(np.arange(n_edges), repeat)
        within = np.arange(first.shape[0]) - np.repeat(np.cumsum(repeat) - repeat, repeat)
        second = order[starts[self.edge_point[first]] + within]
        keep = self.edge_camera[first] <= self.edge_camera[second]
        first, second = first[keep], second[keep]
        block = self.edge_camera[first] * n_cameras + self.edge_camera[second]
        by_block = np.argsort(block, kind="stable")
        self.pair_first, self.pair_second, block = first[by_block], second[by_block], block[by_block]
        bounds = np.flatnonzero(np.r_[True, block[1:] != block[:-1]]) if block.size else np.zeros(0, np.int64)
        self.block_key = block[bounds]
        self.block_start = bounds
        self.block_stop = np.r_[bounds[1:], block.size].astype(np.int64)


def _weighted(lin: Linearization, huber: float | None) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Jacobians and residuals scaled by the square root of the IRLS weights."""
    r = lin.residuals
    w = np.sqrt(huber_weights(np.einsum("mi,mi->m", r, r), huber))
    return lin.jac_camera * w[:, None, None], lin.jac_point * w[:, None, None], r * w[:, None]


class _Normal:
    """The normal equations at one linearisation, solvable for any damping."""

    def __init__(self, s: SchurStructure, lin: Linearization, huber: float | None):
        jc, jp, r = _weighted(lin, huber)
        m, _, c = jc.shape
        jpt = jp.transpose(0, 2, 1)
        self.s, self.c = s, c
        by_camera = jc[s.camera_order].reshape(-1, c)  # one row block per camera: U_i = J_i^T J_i
        bounds = (2 * s.camera_bounds).tolist()
        self.u = np.stack([by_camera[lo:hi].T @ by_camera[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:])])
        self.v = (s.to_point @ (jpt @ jp).reshape(m, 9)).reshape(-1, 3, 3)
        wt = jpt @ jc  # W^T per observation, summed per edge
        if s.to_edge is None:
            self.wt = wt[s.edge_obs]
        else:
            self.wt = (s.to_edge @ wt.reshape(m, 3 * c)).reshape(-1, 3, c)
        self.gc = s.to_camera @ np.einsum("mki,mk->mi", jc, r)
        self.gp = s.to_point @ np.einsum("mki,mk->mi", jp, r)
        if lin.prior_residuals is not None and lin.prior_jacobian is not None:
            jq, rq = lin.prior_jacobian, lin.prior_residuals
            self.u = self.u + np.einsum("cki,ckj->cij", jq, jq)
            self.gc = self.gc + np.einsum("cki,ck->ci", jq, rq)
        self.dc = np.clip(np.diagonal(self.u, axis1=1, axis2=2), 1e-6, 1e32)
        self.dp = np.clip(np.diagonal(self.v, axis1=1, axis2=2), 1e-6, 1e32)

    def gradient_max(self) -> float:
        return float(max(np.abs(self.gc).max(initial=0.0), np.abs(self.gp).max(initial=0.0)))

    def _reduced(self, tt: FloatArray) -> FloatArray:
        """The dense ``(Cc, Cc)`` matrix ``W V^-1 W^T`` from ``tt = V^-1 W^T`` per edge."""
        s, c, n_cam = self.s, self.c, self.s.n_cameras
        first = tt[s.pair_first].reshape(-1, c)
        second = self.wt[s.pair_second].reshape(-1, c)
        blocks = np.zeros((n_cam * n_cam, c, c))
        for key, lo, hi in zip(s.block_key.tolist(), (3 * s.block_start).tolist(), (3 * s.block_stop).tolist()):
            np.dot(first[lo:hi].T, second[lo:hi], out=blocks[key])
        blocks = blocks.reshape(n_cam, n_cam, c, c)
        diag = np.arange(n_cam)
        upper_diag = blocks[diag, diag].copy()
        blocks += blocks.transpose(1, 0, 3, 2)
        blocks[diag, diag] -= upper_diag
        return blocks.transpose(0, 2, 1, 3).reshape(n_cam * c, n_cam * c)

    def solve(self, lam: float) -> tuple[FloatArray, FloatArray] | None:
        """The damped Gauss-Newton step ``(dcam (C, c), dpoint (P, 3))``, or None if not positive definite."""
        s, c, n_cam = self.s, self.c, self.s.n_cameras
        v_inv = inverse_sym3(self.v + lam * (self.dp[:, :, None] * np.eye(3)))
        tt = v_inv[s.edge_point] @ self.wt  # V^-1 W_e^T, (E, 3, c)
        matrix = -self._reduced(tt)
        u = self.u + lam * (self.dc[:, :, None] * np.eye(c))
        index = (np.arange(n_cam)[:, None] * c + np.arange(c)).ravel()
        matrix[index.reshape(n_cam, c, 1), index.reshape(n_cam, 1, c)] += u
        rhs = (-self.gc + s.edge_to_camera @ np.einsum("eki,ek->ei", tt, self.gp[s.edge_point])).ravel()
        scale = 1.0 / np.sqrt(np.maximum(np.diagonal(matrix), 1e-300))
        try:
            factor = scipy.linalg.cho_factor(matrix * scale[:, None] * scale[None, :], lower=True,
                                             check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            return None
        dcam = (scale * scipy.linalg.cho_solve(factor, rhs * scale, check_finite=False)).reshape(n_cam, c)
        if not np.all(np.isfinite(dcam)):
            return None
        wt_dc = s.edge_to_point @ np.einsum("eki,ei->ek", self.wt, dcam[s.edge_camera])
        dpoint = np.einsum("pij,pj->pi", v_inv, -self.gp - wt_dc)
        return dcam, dpoint

    def model_decrease(self, lam: float, dcam: FloatArray, dpoint: FloatArray) -> float:
        """Decrease of the damped quadratic model: ``(lam d^T D d - g^T d) / 2``."""
        damped = lam * (np.sum(self.dc * dcam * dcam) + np.sum(self.dp * dpoint * dpoint))
        return 0.5 * (damped - float(np.sum(self.gc * dcam) + np.sum(self.gp * dpoint)))


def problem_cost(residuals: FloatArray, prior: FloatArray | None, huber: float | None) -> float:
    """Half the Huber loss of the observation residual norms plus half the squared prior residuals."""
    cost = 0.5 * float(np.sum(huber_rho(np.einsum("mi,mi->m", residuals, residuals), huber)))
    if prior is not None:
        cost += 0.5 * float(np.sum(prior * prior))
    return cost


def solve_lm(problem: BlockProblem, structure: SchurStructure, cameras: FloatArray, points: FloatArray,
             options: LMOptions = LMOptions(),
             callback: Callable[[int, float], None] | None = None) -> LMResult:
    """Minimise the problem's cost over ``cameras (C, c)`` and ``points (P, 3)`` (additive updates)."""
    start = time.perf_counter()
    cameras, points = np.array(cameras, dtype=float), np.array(points, dtype=float)
    cost = problem_cost(*problem.evaluate(cameras, points), options.huber)
    initial, lam, nu = cost, options.initial_lambda, 2.0
    iterations = accepted = 0
    termination = "maximum iterations"
    normal = _Normal(structure, problem.linearize(cameras, points), options.huber)
    while iterations < options.max_iterations:
        if normal.gradient_max() <= options.gradient_tolerance:
            termination = "gradient tolerance"
            break
        iterations += 1
        step = normal.solve(lam)
        if step is not None:
            dcam, dpoint = step
            norm_x = np.sqrt(np.sum(cameras**2) + np.sum(points**2))
            norm_d = np.sqrt(np.sum(dcam**2) + np.sum(dpoint**2))
            if norm_d <= options.parameter_tolerance * (norm_x + options.parameter_tolerance):
                termination = "parameter tolerance"
                break
            new_cameras, new_points = cameras + dcam, points + dpoint
            new_cost = problem_cost(*problem.evaluate(new_cameras, new_points), options.huber)
            predicted = normal.model_decrease(lam, dcam, dpoint)
            rho = (cost - new_cost) / predicted if predicted > 0.0 else -1.0
        else:
            rho = -1.0
        if np.isfinite(rho) and rho > 1e-3:
            decrease = cost - new_cost
            cameras, points, cost = new_cameras, new_points, new_cost
            accepted += 1
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if callback is not None:
                callback(iterations, cost)
            if decrease <= options.function_tolerance * cost:
                termination = "function tolerance"
                break
            normal = _Normal(structure, problem.linearize(cameras, points), options.huber)
        else:
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                termination = "damping too large"
                break
    return LMResult(cameras, points, initial, cost, iterations, accepted, time.perf_counter() - start, termination)


__all__ = ["BlockProblem", "LMOptions", "LMResult", "Linearization", "SchurStructure", "inverse_sym3",
           "problem_cost", "solve_lm", "summing_matrix"]
