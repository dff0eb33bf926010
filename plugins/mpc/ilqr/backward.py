"""iLQR's backward and forward passes with bounded controls (control-limited DDP).

State ``x_k = (q_k, v_k)`` (configuration and the velocity ``v_k = u_{k-1}``), control
``w_k`` in ``[-1, 1]`` (:mod:`.inputs`): ``v_{k+1} = g v_k + s w_k``, ``q_{k+1} = q_k +
(e + c g) v_k + c s w_k`` — exactly linear. The merit's Gauss-Newton model
(:class:`~.terms.Quadratic`, in ``u`` and ``q``) becomes, with ``u_k = g v_k + s w_k``,
stage terms in ``z = (q, v, 1, w)``; all of them, and the dynamics, are built for every
step with array operations before the loop.

Backward pass, from the horizon's end: ``M = L_k + F_k' V_{k+1} F_k`` (13 x 13, the
constant coordinate carries gradients and the feed-forward), the Newton step of the
controls from ``M``'s control block (LAPACK ``dposv``, which also gives its inverse ``P``);
a control that step would push past a bound is clamped onto it (feed-forward to the
bound, no feedback) and the others re-solved with it held — from the Newton step by a
rank-one (or -two, -three) correction through ``P``, no second factorisation; then
``V_k``. Where that fails (a free control would leave too, the model would rise, all four
leave: 1.5 % of the clamped steps on the bench) the step's box QP is solved exactly
(:func:`box_qp`). Clamping inside the pass is what finds a bound that stays active over many
steps — a swing accelerating at its limit for 30 steps — in one sweep: ``V_{k+1}``
already knows that the later controls are held.

Forward pass: the gains rolled out (feedback on the deviation of the state from the
nominal), controls clipped to the box, for all line-search step lengths at once.

The loops are the sequential part of iLQR; everything else (stage terms, dynamics, the
forward pass's closed-loop matrices) is built for all steps at once. At these sizes the
cost is per-call overhead, not arithmetic, so the backward pass calls BLAS and LAPACK
directly on operands kept in their column-major layout (numpy's ``@`` costs twice as
much a call): five calls a step. Measured on the 2-core VM (shared; the bench's captured
passes, 150 steps, 70-90 of them clamped, old and new in the same run): 3.9-4.4 ms a
pass, of which 2.1 ms the unclamped recursion (~13 us a step) and ~25 us a clamped step;
before, with numpy calls and a general clamp of four sub-block solves, 7.9-10 ms. The
forward pass is one product a step where nothing is clipped: 0.8 ms for five step
lengths (before: 1.8 ms). The same LQ step for a given clamped set as one banded KKT
solve (:mod:`.kkt`, no Python loop) takes 1.3-2 ms but cannot find that set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import blas, lapack

from .terms import Quadratic

FloatArray = NDArray[np.float64]

#: a control's bound counts as crossed beyond this (keeps a control at its bound from flickering)
BOUND_SLACK = 1e-9
#: regularisation tried on a control block that is not positive definite (relative to its diagonal)
REGULARISATION = (1e-9, 1e-6, 1e-3)
#: columns of the backward pass's extended blocks: the state (q, v, 1), a unit block, the controls
STATE, UNIT, CONTROL = slice(0, 9), slice(9, 13), slice(13, 17)
#: held controls of each pattern (bit i: control i held), and where their rows and columns of ``P`` are
PATTERN_HELD = (np.arange(16)[:, None] >> np.arange(4)[None, :]) & 1 == 1  # (16, 4)
HELD = [np.flatnonzero(held) for held in PATTERN_HELD]
HELD_BLOCK = [(h[:, None], 9 + h[None, :]) for h in HELD]
HELD_COLUMNS = [9 + h for h in HELD]
#: the patterns with one control held, and which
ONE_HELD = {1 << i: i for i in range(4)}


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
        self.dyn = dyn
        # the backward pass's operands, column-major per step: F in the extended columns (zero in the
        # unit block), and F' split into the state's rows and the controls'
        wide = _fortran(np.zeros((n, 9, 17)))
        wide[:, :, STATE], wide[:, :, CONTROL] = dyn[:, :, :9], dyn[:, :, 9:]
        self._dyn = wide
        self._dyn_x = _fortran(dyn[:, :, :9].transpose(0, 2, 1))
        self._dyn_u = _fortran(dyn[:, :, 9:].transpose(0, 2, 1))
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

    def _blocks(self, quad: Quadratic, damping: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The stage matrices' state rows ``(N, 9, 17)`` and control rows ``(N, 4, 17)`` in the extended
        columns (the controls' rows with the identity in the unit block), column-major per step, and
        the terminal value."""
        stage, terminal = self.stages(quad)
        if damping > 0.0:
            eye = 9 + np.arange(4)
            stage[:, eye, eye] *= 1.0 + damping
        n = self.steps
        rows_x, rows_u = _fortran(np.zeros((n, 9, 17))), _fortran(np.zeros((n, 4, 17)))
        rows_x[:, :, STATE], rows_x[:, :, CONTROL] = stage[:, :9, :9], stage[:, :9, 9:]
        rows_u[:, :, STATE], rows_u[:, :, CONTROL] = stage[:, 9:, :9], stage[:, 9:, 9:]
        rows_u[:, :, UNIT] = np.eye(4)
        return rows_x, rows_u, np.asfortranarray(terminal)

    def backward(self, quad: Quadratic, w: FloatArray, damping: float = 0.0) -> Policy:
        """The policy around controls ``w (N, 4)``; ``damping`` scales up the controls' own curvature
        (Levenberg-Marquardt: shorter steps, weaker feedback).

        Per step, BLAS on column-major operands: ``T = V F``, the state's and the controls' rows
        of ``M`` (``[M_xx, 0, M_xu]`` and ``[M_ux, I, Q]``, whose blocks are then contiguous),
        ``dposv`` for ``[g, P] = Q^-1 [M_ux, I]`` (minus the gains and the inverse) and ``V = M_xx -
        M_xu g`` in place; where the step leaves the box :func:`_clamped` corrects ``g`` and ``V``.
        The loop is the minimal sequential recursion: ~13 us a step, ~25 us more where clamped.
        """
        n = self.steps
        rows_x, rows_u, value = self._blocks(quad, damping)
        gains = np.empty((n, 4, 9))
        patterns = np.zeros(n, dtype=int)  # which controls are held, as bits
        dyn, dyn_x, dyn_u = self._dyn, self._dyn_x, self._dyn_u
        controls = w.tolist()
        gemm, posv = blas.dgemm, lapack.dposv
        for k in range(n - 1, -1, -1):
            t = gemm(1.0, value, dyn[k])
            mx = gemm(1.0, dyn_x[k], t, 1.0, rows_x[k], overwrite_c=1)
            mu = gemm(1.0, dyn_u[k], t, 1.0, rows_u[k], overwrite_c=1)
            quu, rhs = mu[:, CONTROL], mu[:, STATE]
            _, sol, info = posv(quu, mu[:, :13])
            if info:
                sol = _solve(quu, mu[:, :13])
            g = sol[:, STATE]
            value = gemm(-1.0, rhs, g, 1.0, mx[:, STATE], trans_a=1, overwrite_c=1)
            steps, wk = sol[:, 8].tolist(), controls[k]
            if max(map(abs, map(float.__sub__, steps, wk))) > 1.0 + BOUND_SLACK:  # the step leaves the box
                g, patterns[k], value = _clamped(sol, quu, rhs, value, steps, wk)
            if k % 8 == 0:  # rounding would otherwise grow the antisymmetric part (x2 a step)
                value = np.asfortranarray(0.5 * (value + value.T))
            gains[k] = g
        # the model's change along the policy at alpha = 1 is half the value's constant term
        return Policy(-gains, PATTERN_HELD[patterns], 0.5 * float(value[8, 8]))

    def forward(self, policy: Policy, w: FloatArray, alphas: FloatArray) -> FloatArray:
        """Controls ``(A, N, 4)`` of the policy rolled out for each step length ``alphas (A,)``, clipped
        to the box, the feedback acting on what the clipping does.

        The row vectors ``y = (dq, dv, alpha, 1)`` move by ``y' = y Phi_k + (w_k - u) B_k'`` with
        ``u = y G_k`` the unclipped controls (``G_k``: the gains and ``w_k``) and ``Phi_k = A_k' +
        K_k' B_k'``, all built for every step at once; the sequential part is then one product a
        step where nothing is clipped, and the test for that is on floats (about 5 us a step).
        """
        n, count = self.steps, len(alphas)
        gains = policy.gains.transpose(0, 2, 1)  # (N, 9, 4)
        drive = _fortran(np.concatenate([gains, w[:, None, :]], axis=1))  # (N, 10, 4): u = y G_k
        phi = _fortran(np.zeros((n, 10, 10)))
        phi[:, :9, :9] = self.step_a + gains @ self.step_b
        phi[:, 9, 9] = 1.0
        push = _fortran(np.zeros((n, 4, 10)))  # B_k', acting on the clipped part
        push[:, :, :9] = self.step_b
        y = np.zeros((count, 10), order="F")
        y[:, 8], y[:, 9] = alphas, 1.0
        out = np.empty((count, n, 4))
        gemm = blas.dgemm
        for k in range(n):
            u = gemm(1.0, y, drive[k])
            flat = u.ravel(order="F").tolist()
            if max(flat) > 1.0 or min(flat) < -1.0:
                wk = np.minimum(np.maximum(u, -1.0), 1.0)
                out[:, k] = wk
                y = gemm(1.0, wk - u, push[k], 1.0, gemm(1.0, y, phi[k]), overwrite_c=1)
            else:
                out[:, k] = u
                y = gemm(1.0, y, phi[k])
        return out


def _fortran(a: FloatArray) -> FloatArray:
    """``a (..., r, c)`` with each trailing matrix column-major (LAPACK's layout), same values."""
    return np.ascontiguousarray(a.swapaxes(-1, -2)).swapaxes(-1, -2)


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


def _clamped(sol: FloatArray, quu: FloatArray, rhs: FloatArray, value: FloatArray, steps: list[float],
             w: list[float]) -> tuple[FloatArray, int, FloatArray]:
    """Minus the gains, the held controls (as bits) and ``V_k`` (``value``: the unclamped one, updated
    in place) at a step whose Newton step ``-g[:, 8]`` leaves the box; ``sol = [g, P]``, ``steps = g[:, 8]``.

    First try, from the Newton step: every control ``H`` it takes out held on its bound (its move
    ``d_H``), the others re-solved — taken if they stay inside and the model descends (the common
    case: on the bench 98.5 % of the clamped steps, three in four with one control held). With ``P = Q^-1``, ``R = g_H - t_H`` (``t_H``: the held rows' target, ``-d_H`` in
    the feed-forward column) and ``Z = P_HH^-1 R``: ``x = g - P_:H Z``, the model at the
    feed-forward ``(R_8' Z_8 - q' g_8) / 2`` and ``V_k = V + R' Z`` — no refactorisation. Else
    :func:`_clamp` decides, and ``V_k = V + (x - g)' Q (x - g)`` (``g`` minimises the model).
    """
    held = [s > 1.0 + wi or s < wi - 1.0 for s, wi in zip(steps, w)]  # the Newton step -s leaves the box
    pattern = held[0] + 2 * held[1] + 4 * held[2] + 8 * held[3]
    moves = [(-1.0 - wi if s > 0.0 else 1.0 - wi) if h else 0.0 for s, wi, h in zip(steps, w, held)]
    q = rhs[:, 8].tolist()
    descent = sum(map(float.__mul__, q, steps))  # the model at the Newton step is -descent / 2
    if pattern in ONE_HELD:
        fast = _hold_one(sol, value, steps, w, moves, ONE_HELD[pattern], descent)
    elif pattern != 15:
        fast = _hold_some(sol, value, steps, w, moves, pattern, descent)
    else:
        fast = None
    if fast is not None:
        return fast[0], pattern, fast[1]
    x, clamped = _clamp(quu, rhs, np.array(w))
    delta = x - sol[:, STATE]
    return x, int(clamped @ (1 << np.arange(4))), np.asfortranarray(value + delta.T @ quu @ delta)


def _hold_one(sol: FloatArray, value: FloatArray, steps: list[float], w: list[float], moves: list[float],
              h: int, descent: float) -> tuple[FloatArray, FloatArray] | None:
    """:func:`_clamped`'s first try with one control ``h`` held: ``x = g - P_:h R / P_hh`` and ``V += R R' /
    P_hh``, two rank-one updates (``dger``, about 6 us); None if a free control leaves or the model rises."""
    p = float(sol[h, 9 + h])
    r = sol[h, :9].copy()
    r[8] = r8 = steps[h] + moves[h]
    if r8 * r8 / p >= descent:
        return None
    x = blas.dger(-1.0 / p, sol[:, 9 + h], r, a=sol[:, STATE])
    x[h, :8] = 0.0  # (to rounding already)
    x[h, 8] = -moves[h]
    if not all([wi - 1.0 <= v <= wi + 1.0 for v, wi in zip(x[:, 8].tolist(), w)]):
        return None
    return x, blas.dger(1.0 / p, r, r, a=value, overwrite_a=1)


def _hold_some(sol: FloatArray, value: FloatArray, steps: list[float], w: list[float], moves: list[float],
               pattern: int, descent: float) -> tuple[FloatArray, FloatArray] | None:
    """:func:`_clamped`'s first try with two or three controls held: ``Z`` from one ``dposv`` on
    ``P_HH``; None if a free control leaves or the model rises."""
    index = HELD[pattern]
    r = sol[index, :9]
    r8 = [steps[i] + moves[i] for i in index.tolist()]
    r[:, 8] = r8
    _, z, info = lapack.dposv(sol[HELD_BLOCK[pattern]], r)
    if info or sum(map(float.__mul__, r8, z[:, 8].tolist())) >= descent:
        return None
    x = blas.dgemm(-1.0, sol[:, HELD_COLUMNS[pattern]], z, 1.0, sol[:, STATE])
    x[index, :8] = 0.0
    x[index, 8] = [-moves[i] for i in index.tolist()]
    if not all([wi - 1.0 <= v <= wi + 1.0 for v, wi in zip(x[:, 8].tolist(), w)]):
        return None
    return x, blas.dgemm(1.0, r, z, 1.0, value, trans_a=1, overwrite_c=1)


def _clamp(quu: FloatArray, rhs: FloatArray, w: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Minus the gains where holding the Newton step's leavers fails (:func:`_clamped`): the
    feed-forward from the box-constrained step QP ``min 1/2 d'Q d + q'd, -1 <= w + d <= 1``
    (:func:`box_qp`), the free controls' feedback from their block. Held controls get no feedback:
    they stay at their bound whatever the state does. (Holding all leavers at once can raise the
    model, by up to 1e5 a step on the bench's cold start, when several leave together.)
    """
    d, held = box_qp(quu, rhs[:, 8], -1.0 - w, 1.0 - w)
    out = np.zeros((4, 9))
    out[:, 8] = -d
    free = ~held
    if free.any():
        out[free, :8] = _solve(quu[free][:, free], rhs[free, :8])
    return out, held


#: the 81 faces of a 4-d box: each control free (0), on its lower (1) or its upper bound (2)
FACES = np.array(np.meshgrid(*[np.arange(3)] * 4, indexing="ij")).reshape(4, -1).T
FACE_FREE = FACES == 0
FACE_FREE_PAIRS = FACE_FREE[:, :, None] & FACE_FREE[:, None, :]


def box_qp(quu: FloatArray, q: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``min 1/2 d'Q d + q'd, lo <= d <= hi`` (``Q`` positive definite, 4 x 4) and the controls on a bound.

    The minimiser lies in the box and minimises the model on the face of the box it lies on,
    so it is the face minimiser of least value among those in the box: all 81 of them from one
    batched solve (the held controls' rows and columns replaced by the identity's): about 100 us,
    two thirds of the primal active-set method it replaces (sub-block solves from ``d = 0``), and
    exact whatever the number of active bounds.
    """
    bound = np.where(FACES == 1, lo, np.where(FACES == 2, hi, 0.0))  # (81, 4): the held controls' values
    system = np.where(FACE_FREE_PAIRS, quu, np.eye(4))
    d = np.linalg.solve(system, np.where(FACE_FREE, -(q + bound @ quu), bound)[:, :, None])[:, :, 0]
    outside = np.maximum(d - hi, lo - d).max(axis=1)
    value = np.sum((0.5 * (d @ quu) + q) * d, axis=1)
    best = int(np.argmin(np.where(outside <= 1e-12 * (1.0 + np.abs(d).max()), value, np.inf)))
    return np.clip(d[best], lo, hi), ~FACE_FREE[best]
