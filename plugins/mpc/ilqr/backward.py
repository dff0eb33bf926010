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
cost is per-call overhead, not arithmetic, so the passes call BLAS and LAPACK directly
on operands kept in their column-major layout (numpy's ``@`` costs twice as much a call),
with positional arguments (f2py's keyword parsing costs a quarter of a call), writing in
place into buffers made once per step grid whose per-step views are made once too (a view
costs a sixth of a call): four calls an unclamped step of the backward pass; a held step
decided on Python floats and corrected by rank-one updates (no fancy indexing: 3 us a
call). Measured on the 2-core VM (the bench's captured passes, 150 steps, 84 of them
clamped on average; CPU time, old and new in the same run): 2.0-2.2 ms a pass against 3.3-3.5
ms before (ninth 2026-12-17 session; the seventh's rework had taken it from 7.9-10 ms); the
forward pass, one product a step where nothing is clipped giving the controls and the next
state together, 0.27-0.29 ms for five step lengths against 0.70 ms. The same LQ step for a
given clamped set as one banded KKT solve (:mod:`.kkt`, no Python loop) takes 1.3-2 ms but
cannot find that set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import blas, lapack

from .terms import Quadratic

FloatArray = NDArray[np.float64]

EYE = np.eye(4)
#: steps whose dynamics agree to this (relative) share one matrix in the backward pass
SAME_DYNAMICS = 1e-12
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
#: the patterns with one or two controls held: which (-1: none)
HELD_PAIRS = {**{1 << i: (i, -1) for i in range(4)},
              **{(1 << i) | (1 << j): (i, j) for i in range(4) for j in range(i + 1, 4)}}
#: the free controls where one control is held (by its index), where two are (by their pattern)
FREE_ONE = {i: tuple(f for f in range(4) if f != i) for i in range(4)}
FREE_TWO = {pattern: tuple(f for f in range(4) if f not in pair)
            for pattern, pair in HELD_PAIRS.items() if pair[1] >= 0}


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
        # the products that carry the input terms onto (v, w): g_i g_j, g_i s_j, s_i g_j, s_i s_j
        self._mix_vv, self._mix_vw = gain[:, :, None] * gain[:, None, :], gain[:, :, None] * scale[:, None, :]
        self._mix_wv, self._mix_ww = scale[:, :, None] * gain[:, None, :], scale[:, :, None] * scale[:, None, :]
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
        # the backward pass's stage matrices (N, 13, 17), each step's column-major, filled anew by each
        # pass, and the views of their blocks that the calls take, made once: the first dgemm of a
        # step writes into the step's matrix in place, which the views then see (checked: a copy
        # would be a different object)
        rows = self._rows = np.zeros((n, 17, 13)).transpose(0, 2, 1)
        self._views = (list(rows), list(rows[:, 9:, CONTROL]), list(rows[:, 9:, :13]), list(rows[:, 9:, STATE]),
                       list(rows[:, :9, STATE]))
        self._dyn_list = list(wide)
        self._dyn_t_list = list(_fortran(dyn.transpose(0, 2, 1)))  # F' (13, 9): the state's rows, the controls'
        if n > 2 and np.allclose(dyn[2:], dyn[1], rtol=SAME_DYNAMICS, atol=0.0):
            # steps 1..N-1 have the same length (the grid's step lengths are differences of machine
            # times: equal to rounding): the pass then reads one matrix, kept in cache, not N
            self._dyn_list[2:] = [self._dyn_list[1]] * (n - 2)
            self._dyn_t_list[2:] = [self._dyn_t_list[1]] * (n - 2)
        # forward pass: y' = y A' + dw B' with the row vector y = (dq, dv, alpha)
        self.step_a = np.ascontiguousarray(dyn[:, :, :9].transpose(0, 2, 1))  # (N, 9, 9)
        self.step_b = np.ascontiguousarray(dyn[:, :, 9:].transpose(0, 2, 1))  # (N, 4, 9)
        push = _fortran(np.zeros((n, 4, 10)))  # B_k', acting on the clipped part
        push[:, :, :9] = self.step_b
        self._push = list(push)
        self._forward: dict[int, tuple] = {}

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

    def _blocks(self, quad: Quadratic, damping: float) -> tuple[FloatArray, FloatArray]:
        """The stage matrices' rows ``(13, 17)`` per step in the extended columns — the state's rows
        ``[L_xx, 0, L_xu]``, the controls' ``[L_ux, I, L_uu]`` (the identity in the unit block; the
        controls' own curvature scaled by ``1 + damping``) — ``(N, 13, 17)``, each step's matrix
        column-major, and the terminal value; built for all steps at once straight into that layout,
        the pass's own buffer (``_rows``: each pass overwrites it, its views are made once)."""
        gain, scale = self.mix[:, :4], self.mix[:, 4:]
        rows = self._rows
        rows.fill(0.0)
        # u = g v + s w: the input terms in (v, w), uu g_i g_j ... uu s_i s_j, written in place
        uu = quad.uu
        np.multiply(uu, self._mix_vv, out=rows[:, 4:8, 4:8])
        np.multiply(uu, self._mix_vw, out=rows[:, 4:8, CONTROL])
        np.multiply(uu, self._mix_wv, out=rows[:, 9:13, 4:8])
        ww = self._mix_ww * (1.0 + damping * EYE) if damping > 0.0 else self._mix_ww
        np.multiply(uu, ww, out=rows[:, 9:13, CONTROL])
        np.multiply(quad.u, gain, out=rows[:, 4:8, 8])
        np.multiply(quad.u, scale, out=rows[:, 9:13, 8])
        rows[:, 8, 4:8], rows[:, 8, CONTROL] = rows[:, 4:8, 8], rows[:, 9:13, 8]
        rows[1:, :4, :4] = quad.qq[:-1]
        rows[1:, :4, 8] = rows[1:, 8, :4] = quad.q[:-1]
        rows[:, 9:13, UNIT] = np.eye(4)
        terminal = np.zeros((9, 9), order="F")
        terminal[:4, :4] = quad.qq[-1]
        terminal[:4, 8] = terminal[8, :4] = quad.q[-1]
        return rows, terminal

    def backward(self, quad: Quadratic, w: FloatArray, damping: float = 0.0) -> Policy:
        """The policy around controls ``w (N, 4)``; ``damping`` scales up the controls' own curvature
        (Levenberg-Marquardt: shorter steps, weaker feedback).

        Per step, BLAS on column-major operands: ``T = V F``, then the stage's rows of ``M`` (``[M_xx,
        0, M_xu]`` and ``[M_ux, I, Q]``, one ``dgemm`` into the stage's own matrix), ``dposv`` for
        ``[g, P] = Q^-1 [M_ux, I]`` (minus the gains and the inverse) and ``V = M_xx - M_xu g``;
        where the step leaves the box, the controls it takes out are held (:func:`_hold`: ``g`` and
        ``V`` corrected in place by rank-one updates). Four calls a step, the box test on floats.
        """
        n = self.steps
        _, value = self._blocks(quad, damping)
        rows, quus, rights, muxs, mxxs = self._views
        sols: list[FloatArray] = [None] * n  # type: ignore[list-item]
        patterns = [0] * n  # which controls are held, as bits
        dyn, dyn_t = self._dyn_list, self._dyn_t_list
        # the box of the Newton step's feed-forward around w: exact, and with the slack that lets a
        # control at its bound stay unclamped
        below, above = (w - 1.0).tolist(), (w + 1.0).tolist()
        lower, upper = (w - (1.0 + BOUND_SLACK)).tolist(), (w + (1.0 + BOUND_SLACK)).tolist()
        gemm, posv = blas.dgemm, lapack.dposv
        for k in range(n - 1, -1, -1):
            # (positional arguments: f2py's keyword parsing costs a quarter of a call)
            if gemm(1.0, dyn_t[k], gemm(1.0, value, dyn[k]), 1.0, rows[k], 0, 0, 1) is not rows[k]:
                raise RuntimeError("dgemm did not update the stage matrix in place")
            quu, rhs = quus[k], muxs[k]
            _, sol, info = posv(quu, rights[k])
            if info:
                sol = _solve(quu, rights[k])
            value = gemm(-1.0, rhs, sol[:, STATE], 1.0, mxxs[k], 1)
            sols[k] = sol
            s0, s1, s2, s3 = steps = sol[:, 8].tolist()
            lo, hi = lower[k], upper[k]
            if not (lo[0] <= s0 <= hi[0] and lo[1] <= s1 <= hi[1] and lo[2] <= s2 <= hi[2]
                    and lo[3] <= s3 <= hi[3]):  # the Newton step -s leaves the box
                held = _hold(sol, rhs, value, steps, below[k], above[k])
                if held < 0:  # holding the leavers fails: the step's box QP
                    x, clamped = _clamp(quu, rhs, w[k])
                    delta = x - sol[:, STATE]
                    value = np.asfortranarray(value + delta.T @ quu @ delta)
                    patterns[k] = int(clamped @ (1 << np.arange(4)))
                    sol[:, STATE] = x
                else:
                    patterns[k] = held
            if k % 8 == 0:  # rounding would otherwise grow the antisymmetric part (x2 a step)
                value = (value + value.T).T  # (exactly symmetric: its transpose is column-major)
                value *= 0.5
        gains = np.array(sols)[:, :, :9]
        # the model's change along the policy at alpha = 1 is half the value's constant term
        return Policy(-gains, PATTERN_HELD[patterns], 0.5 * float(value[8, 8]))

    def _forward_buffers(self, count: int) -> tuple:
        """The forward pass's buffers for ``count`` step lengths, made once, and their views: each step's
        ``[G_k, Phi_k]`` (N, 10, 14) and the product ``[u, y']`` (count, 14) it writes in place into
        its own column-major block — ``u``, the next ``y`` and ``u``'s values as a flat vector."""
        kept = self._forward.get(count)
        if kept is None:
            n = self.steps
            both = np.zeros((n, 14, 10)).transpose(0, 2, 1)  # (N, 10, 14), each step's column-major
            both[:, 9, 13] = 1.0
            flat = np.zeros((n, 14 * count))
            result = flat.reshape(n, 14, count).transpose(0, 2, 1)
            kept = self._forward[count] = (both, list(both), result, list(result), list(result[:, :, :4]),
                                           list(result[:, :, 4:]), list(flat))
        return kept

    def forward(self, policy: Policy, w: FloatArray, alphas: FloatArray) -> FloatArray:
        """Controls ``(A, N, 4)`` of the policy rolled out for each step length ``alphas (A,)``, clipped
        to the box, the feedback acting on what the clipping does.

        The row vectors ``y = (dq, dv, alpha, 1)`` move by ``y' = y Phi_k + (w_k - u) B_k'`` with
        ``u = y G_k`` the unclipped controls (``G_k``: the gains and ``w_k``) and ``Phi_k = A_k' +
        K_k' B_k'``, all built for every step at once, side by side (``[G_k, Phi_k]``, column-major);
        the sequential part is then one product a step where nothing is clipped (giving ``u`` and the
        next ``y`` together, in place), and the test for that one ``idamax`` (about 1.5 us a step).
        """
        n, count = self.steps, len(alphas)
        both, steps, result, results, us, ys, flats = self._forward_buffers(count)
        gains = policy.gains.transpose(0, 2, 1)  # (N, 9, 4)
        both[:, :9, :4] = gains
        both[:, 9, :4] = w
        np.add(self.step_a, gains @ self.step_b, out=both[:, :9, 4:13])
        size, push = 4 * count, self._push
        y = np.zeros((count, 10), order="F")
        y[:, 8], y[:, 9] = alphas, 1.0
        gemm, largest = blas.dgemm, blas.idamax
        for k in range(n):
            if gemm(1.0, y, steps[k], 0.0, results[k], 0, 0, 1) is not results[k]:
                raise RuntimeError("dgemm did not write the step's product in place")
            y = ys[k]  # (a contiguous block)
            values = flats[k]
            if abs(values.item(largest(values, size))) > 1.0:  # a control leaves the box: clip it
                u = us[k]
                wk = np.minimum(np.maximum(u, -1.0), 1.0)
                gemm(1.0, wk - u, push[k], 1.0, y, 0, 0, 1)
                u[...] = wk
        return np.ascontiguousarray(result[:, :, :4].transpose(1, 0, 2))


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


def _hold(sol: FloatArray, rhs: FloatArray, value: FloatArray, steps: list[float], lo: list[float],
          hi: list[float]) -> int:
    """Holds the controls ``H`` that the Newton step ``-g[:, 8]`` takes out of the box on their bound
    (their move ``d_H``) and re-solves the others, at a step where ``sol = [g, P]``, ``steps =
    g[:, 8]`` and the box of ``g[:, 8]`` is ``[lo, hi] = [w - 1, w + 1]``; taken if the free ones stay
    inside and the model descends (on the bench 98.5 % of the clamped steps, three in four with one
    control held). Returns the held pattern (as bits), with ``sol[:, :9]`` and ``value`` (``V_k`` of
    the Newton step) changed in place into the held step's ``x`` and ``V_k``; or -1 if holding fails
    (nothing changed: :func:`_clamp` decides).

    With ``P = Q^-1``, ``R = g_H - t_H`` (``t_H``: the held rows' target, ``-d_H`` in the
    feed-forward column) and ``Z = P_HH^-1 R``: ``x = g - P_:H Z``, the model at the feed-forward
    ``(R_8' Z_8 - q' g_8) / 2`` and ``V_k = V + R' Z`` — no refactorisation. One or two controls
    held (all but a few in a thousand of the held steps) are decided on floats, ``P_HH^-1`` in
    closed form, and done by rank-one updates (``dger``, ``dgemm``); three by one ``dposv`` on
    ``P_HH``. Python floats and unrolled tests: this runs at half the steps of every pass.
    """
    s0, s1, s2, s3 = steps
    pattern = ((s0 > hi[0] or s0 < lo[0]) + 2 * (s1 > hi[1] or s1 < lo[1]) + 4 * (s2 > hi[2] or s2 < lo[2])
               + 8 * (s3 > hi[3] or s3 < lo[3]))
    if pattern == 15:
        return -1
    q0, q1, q2, q3 = rhs[:, 8].tolist()
    descent = q0 * s0 + q1 * s1 + q2 * s2 + q3 * s3  # the model at the Newton step: -descent / 2
    pair = HELD_PAIRS.get(pattern)
    dger = blas.dger
    if pair is not None:
        h, j = pair
        column_h = sol[:, 9 + h].tolist()
        move_h = -hi[h] if steps[h] > hi[h] else -lo[h]  # onto the bound it crosses: -1 - w or 1 - w
        rh = steps[h] + move_h
        if j < 0:  # one control held: Z = R / P_hh
            p = column_h[h]
            if rh * rh / p >= descent:
                return -1
            c = rh / p
            for i in FREE_ONE[h]:  # the free controls' new feed-forward must stay inside
                if not (lo[i] <= steps[i] - column_h[i] * c <= hi[i]):
                    return -1
            r = sol[h, :9].copy()
            r[8] = rh
            # (positional arguments: alpha, x, y, incx, incy, a, overwrite_x, overwrite_y, overwrite_a)
            g = sol[:, STATE]
            if dger(1.0 / p, r, r, 1, 1, value, 0, 0, 1) is not value or dger(
                    -1.0 / p, sol[:, 9 + h], r, 1, 1, g, 0, 0, 1) is not g:
                raise RuntimeError("dger did not update in place")
            sol[h, :8] = 0.0  # (to rounding already)
            sol[h, 8] = -move_h
            return pattern
        column_j = sol[:, 9 + j].tolist()
        a, b, d = column_h[h], column_h[j], column_j[j]
        det = a * d - b * b
        if not (a > 0.0 and det > 0.0):  # P_HH not positive definite (as dposv would find)
            return -1
        move_j = -hi[j] if steps[j] > hi[j] else -lo[j]
        rj = steps[j] + move_j
        zh, zj = (d * rh - b * rj) / det, (a * rj - b * rh) / det
        if rh * zh + rj * zj >= descent:
            return -1
        for i in FREE_TWO[pattern]:
            if not (lo[i] <= steps[i] - column_h[i] * zh - column_j[i] * zj <= hi[i]):
                return -1
        both = slice(h, j + 1, j - h)  # rows h and j (a slice: numpy's fancy indexing costs 3 us a call)
        r = sol[both, :9].copy()  # R (2, 9), Z = P_HH^-1 R
        r[:, 8] = rh, rj
        z = blas.dgemm(1.0 / det, np.array(((d, -b), (-b, a)), order="F"), r)
        g = sol[:, STATE]
        if (blas.dgemm(1.0, r, z, 1.0, value, 1, 0, 1) is not value
                or blas.dgemm(-1.0, sol[:, 9 + h:10 + j:j - h], z, 1.0, g, 0, 0, 1) is not g):
            raise RuntimeError("dgemm did not update in place")
        sol[both, :8] = 0.0
        sol[both, 8] = -move_h, -move_j
        return pattern
    moves = [0.0 if not pattern >> i & 1 else -hi[i] if steps[i] > hi[i] else -lo[i] for i in range(4)]
    index = HELD[pattern]
    r = sol[index, :9]
    r8 = [steps[i] + moves[i] for i in index.tolist()]
    r[:, 8] = r8
    _, z, info = lapack.dposv(sol[HELD_BLOCK[pattern]], r)
    if info or sum(map(float.__mul__, r8, z[:, 8].tolist())) >= descent:
        return -1
    x = blas.dgemm(-1.0, sol[:, HELD_COLUMNS[pattern]], z, 1.0, sol[:, STATE])
    x[index, :8] = 0.0
    x[index, 8] = [-moves[i] for i in index.tolist()]
    if not all([a <= v <= b for v, a, b in zip(x[:, 8].tolist(), lo, hi)]):
        return -1
    if blas.dgemm(1.0, r, z, 1.0, value, 1, 0, 1) is not value:
        raise RuntimeError("dgemm did not update in place")
    sol[:, STATE] = x
    return pattern


def _clamp(quu: FloatArray, rhs: FloatArray, w: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Minus the gains where holding the Newton step's leavers fails (:func:`_hold`): the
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
FACE_LOWER, FACE_UPPER = FACES == 1, FACES == 2


def box_qp(quu: FloatArray, q: FloatArray, lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """``min 1/2 d'Q d + q'd, lo <= d <= hi`` (``Q`` positive definite, 4 x 4) and the controls on a bound.

    The minimiser lies in the box and minimises the model on the face of the box it lies on,
    so it is the face minimiser of least value among those in the box: all 81 of them from one
    batched solve (the held controls' rows and columns replaced by the identity's): about 100 us,
    two thirds of the primal active-set method it replaces (sub-block solves from ``d = 0``), and
    exact whatever the number of active bounds.
    """
    bound = FACE_LOWER * lo + FACE_UPPER * hi  # (81, 4): the held controls' values
    system = np.where(FACE_FREE_PAIRS, quu, EYE)
    d = np.linalg.solve(system, np.where(FACE_FREE, -(q + bound @ quu), bound)[:, :, None])[:, :, 0]
    outside = np.maximum(d - hi, lo - d).max(axis=1)
    value = np.sum((0.5 * (d @ quu) + q) * d, axis=1)
    best = int(np.argmin(np.where(outside <= 1e-12 * (1.0 + np.abs(d).max()), value, np.inf)))
    return np.clip(d[best], lo, hi), ~FACE_FREE[best]
