"""iLQR's backward and forward passes with bounded controls (control-limited DDP).

State ``x_k = (q_k, v_k)`` (configuration and the velocity ``v_k = u_{k-1}``), control
``w_k`` in ``[-1, 1]`` (:mod:`.inputs`): ``v_{k+1} = g v_k + s w_k``, ``q_{k+1} = q_k +
(e + c g) v_k + c s w_k`` — exactly linear. The merit's Gauss-Newton model
(:class:`~.terms.Quadratic`, in ``u`` and ``q``) becomes, with ``u_k = g v_k + s w_k``,
stage terms in ``z = (q, v, 1, w)``; all of them, and the dynamics, are built for every
step with array operations before the loop.

Backward pass, from the horizon's end: ``M = L_k + F_k' V_{k+1} F_k`` (13 x 13, the
constant coordinate carries gradients and the feed-forward), the Newton step of the
controls from ``M``'s control block (LAPACK ``dposv``); a control that step would push
past a bound is clamped onto it (feed-forward to the bound, no feedback) and the
others re-solved with it held; then ``V_k``. Clamping inside the pass is what finds a
bound that stays active over many steps — a swing accelerating at its limit for 30
steps — in one sweep: ``V_{k+1}`` already knows that the later controls are held.

Forward pass: the gains rolled out (feedback on the deviation of the state from the
nominal), controls clipped to the box, for all line-search step lengths at once.

The loops are the sequential part of iLQR and are kept to small matrix products and one
4 x 4 Cholesky solve per step (two where a control is clamped). Measured on the 2-core
VM (shared, 150 steps): backward pass 3-5 ms without clamps, up to ~9 ms with a clamp
at every step; forward pass 1.5-3 ms for five step lengths together — nearly all of it
numpy's per-call overhead (1-4 us a call, ~15 calls a step backward, 5 forward), not
arithmetic. The same LQ step for a given clamped set as one banded KKT solve
(:mod:`.kkt`, no Python loop) takes 1.3-2 ms but cannot find that set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from .terms import Quadratic

FloatArray = NDArray[np.float64]

#: a control's bound counts as crossed beyond this (keeps a control at its bound from flickering)
BOUND_SLACK = 1e-9
#: regularisation tried on a control block that is not positive definite (relative to its diagonal)
REGULARISATION = (1e-9, 1e-6, 1e-3)


class BackwardFailed(np.linalg.LinAlgError):
    """A step's control block stayed indefinite after regularisation."""


@dataclass(frozen=True)
class Policy:
    """The backward pass's result: ``dw_k = K_k dx_k + alpha k_k`` (clamped rows: only their move)."""

    gains: FloatArray  # (N, 4, 9): feedback on (dq, dv) and, last column, the feed-forward k
    clamped: NDArray[np.bool_]  # (N, 4) controls held at a bound
    expected: float  # the model's merit change along the policy (alpha = 1; negative)


class BoxDdp:
    """Backward and forward passes for one problem's dynamics (``lead`` = c, ``trail`` = e per step;
    ``gain`` = g, ``scale`` = s per step and actuator)."""

    def __init__(self, lead: FloatArray, trail: FloatArray, gain: FloatArray, scale: FloatArray):
        n = self.steps = len(lead)
        eye = np.arange(4)
        self.mix = np.concatenate([gain, scale], axis=1)  # (N, 8): du / d(v, w), per actuator
        dyn = np.zeros((n, 9, 13))  # (q', v', 1) from (q, v, 1, w)
        dyn[:, eye, eye] = 1.0
        dyn[:, eye, 4 + eye] = trail[:, None] + lead[:, None] * gain
        dyn[:, eye, 9 + eye] = lead[:, None] * scale
        dyn[:, 4 + eye, 4 + eye] = gain
        dyn[:, 4 + eye, 9 + eye] = scale
        dyn[:, 8, 8] = 1.0
        self.dyn, self.dyn_t = dyn, np.ascontiguousarray(dyn.transpose(0, 2, 1))
        # forward pass: y' = y A' + dw B' with the row vector y = (dq, dv, alpha)
        self.step_a = np.ascontiguousarray(dyn[:, :, :9].transpose(0, 2, 1))  # (N, 9, 9)
        self.step_b = np.ascontiguousarray(dyn[:, :, 9:].transpose(0, 2, 1))  # (N, 4, 9)

    def stages(self, quad: Quadratic) -> tuple[FloatArray, FloatArray]:
        """Stage matrices ``(N, 13, 13)`` in ``(q, v, 1, w)`` and the terminal value ``(9, 9)``."""
        n = self.steps
        vw = np.r_[4:8, 9:13]
        stage = np.zeros((n, 13, 13))
        mix = self.mix
        stage[:, vw[:, None], vw[None, :]] = np.tile(quad.uu, (1, 2, 2)) * mix[:, :, None] * mix[:, None, :]
        stage[:, vw, 8] = stage[:, 8, vw] = np.tile(quad.u, (1, 2)) * mix
        stage[1:, :4, :4] = quad.qq[:-1]
        stage[1:, :4, 8] = stage[1:, 8, :4] = quad.q[:-1]
        terminal = np.zeros((9, 9))
        terminal[:4, :4] = quad.qq[-1]
        terminal[:4, 8] = terminal[8, :4] = quad.q[-1]
        return stage, terminal

    def backward(self, quad: Quadratic, w: FloatArray, damping: float = 0.0) -> Policy:
        """The policy around controls ``w (N, 4)``; ``damping`` scales up the controls' own curvature
        (Levenberg-Marquardt: shorter steps, weaker feedback)."""
        n = self.steps
        stage, value = self.stages(quad)
        if damping > 0.0:
            eye = 9 + np.arange(4)
            stage[:, eye, eye] *= 1.0 + damping
        gains = np.empty((n, 4, 9))
        clamped = np.zeros((n, 4), dtype=bool)
        dyn, dyn_t = self.dyn, self.dyn_t
        low, high = w - 1.0 - BOUND_SLACK, w + 1.0 + BOUND_SLACK  # the step -g[:, 8] crosses a bound beyond
        posv = lapack.dposv
        for k in range(n - 1, -1, -1):
            m = stage[k] + dyn_t[k] @ (value @ dyn[k])
            quu, rhs = m[9:, 9:], m[9:, :9]
            _, g, info = posv(quu, rhs)  # minus the gains
            if info:
                g = _solve(quu, rhs)
            step = g[:, 8]
            if (step < low[k]).any() or (step > high[k]).any():
                g, clamped[k] = _clamp(quu, rhs, w[k], g)
                cross = m[:9, 9:] @ g
                value = m[:9, :9] - cross - cross.T + g.T @ quu @ g
            else:
                value = m[:9, :9] - rhs.T @ g
            if k % 8 == 0:  # rounding would otherwise grow the antisymmetric part (x2 a step)
                value = 0.5 * (value + value.T)
            gains[k] = g
        # the model's change along the policy at alpha = 1 is half the value's constant term
        return Policy(-gains, clamped, 0.5 * float(value[8, 8]))

    def forward(self, policy: Policy, w: FloatArray, alphas: FloatArray) -> FloatArray:
        """Controls ``(A, N, 4)`` of the policy rolled out for each step length ``alphas (A,)``."""
        y = np.zeros((len(alphas), 9))
        y[:, 8] = alphas
        out = np.empty((len(alphas),) + w.shape)
        gains, step_a, step_b = policy.gains.transpose(0, 2, 1), self.step_a, self.step_b
        for k in range(self.steps):
            wk = np.minimum(np.maximum(w[k] + y @ gains[k], -1.0), 1.0)
            out[:, k] = wk
            y = y @ step_a[k] + (wk - w[k]) @ step_b[k]
        return out


def _solve(block: FloatArray, rhs: FloatArray) -> FloatArray:
    """``block^-1 rhs`` for a symmetric positive definite ``block`` (regularised if it is not)."""
    _, x, info = lapack.dposv(block, rhs)
    if info == 0:
        return x
    scale = float(np.max(np.abs(np.diag(block)))) or 1.0
    for reg in REGULARISATION:
        _, x, info = lapack.dposv(block + reg * scale * np.eye(len(block)), rhs)
        if info == 0:
            return x
    raise BackwardFailed("a step's control block is not positive definite")


def _clamp(quu: FloatArray, rhs: FloatArray, w: FloatArray, g: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Minus the gains when the Newton step ``-g[:, 8]`` leaves the box: the feed-forward from the
    box-constrained step QP ``min 1/2 d'Q d + q'd, -1 <= w + d <= 1``, the free controls' feedback
    from their block. Held controls get no feedback: they stay at their bound whatever the state does.

    First try: hold every control the Newton step takes out on its bound and re-solve the others;
    taken if they stay inside and the model descends (the common case, one extra 3 x 3 solve).
    Otherwise the QP by a primal active-set method from ``d = 0``: a Newton step on the free
    controls, cut at the first bound it meets, which is then held; a held control whose gradient
    points back inside is released. Every step descends (holding all leavers at once can raise the
    model, by up to 1e5 a step on the bench's cold start, when several leave together).
    """
    lo, hi = -1.0 - w, 1.0 - w
    q = rhs[:, 8]
    newton = -g[:, 8]
    held = (newton < lo) | (newton > hi)
    d = np.minimum(np.maximum(newton, lo), hi)
    free = ~held
    out = np.zeros((4, 9))
    if free.any():
        known = rhs[free]  # a copy (boolean index): feedback columns and, last, the feed-forward's
        known[:, 8] += quu[free][:, held] @ d[held]
        solved = _solve(quu[free][:, free], known)  # the free controls' feedback and feed-forward at once
        d[free] = -solved[:, 8]
        if (d >= lo).all() and (d <= hi).all() and q @ d + 0.5 * d @ quu @ d < 0.0:
            out[free] = solved
            out[held, 8] = -d[held]
            return out, held
    d, held = _box_qp(quu, q, lo, hi, newton)
    out[:, 8] = -d
    free = ~held
    if free.any():
        out[free, :8] = _solve(quu[free][:, free], rhs[free, :8])
    return out, held


def _box_qp(quu: FloatArray, q: FloatArray, lo: FloatArray, hi: FloatArray, newton: FloatArray
            ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``min 1/2 d'Q d + q'd, lo <= d <= hi`` (``lo <= 0 <= hi``) by a primal active set from ``d = 0``."""
    d = np.zeros(4)
    held = np.zeros(4, dtype=bool)
    target = newton
    for _ in range(8):
        move = target - d
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(move > 0, (hi - d) / move, np.where(move < 0, (lo - d) / move, np.inf))
        first = int(np.argmin(room))
        if room[first] < 1.0:  # cut at the first bound met and hold it
            d = d + room[first] * move
            d[first] = hi[first] if move[first] > 0 else lo[first]
            held[first] = True
        else:
            d = target
            grad = quu @ d + q
            wrong = held & (((d >= hi) & (grad > 0)) | ((d <= lo) & (grad < 0)))  # would rather move inside
            if not wrong.any():
                break
            held[int(np.argmax(np.where(wrong, np.abs(grad), -1.0)))] = False
        free = ~held
        target = d.copy()
        if free.any():
            target[free] = -_solve(quu[free][:, free], q[free] + quu[free][:, held] @ d[held])
    return d, held
