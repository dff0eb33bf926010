"""Cost and constraint terms of one tick's problem, for every step at once.

Variables: the inputs ``u (N, 4)`` (velocities at the step ends, as in :mod:`..problem`)
and the states ``q (N+1, 4)`` they roll out to from the measured ``q0`` and ``v0``.
The cost is the one the ``osqp`` plugin minimises — tracking of the output ``h(q)``
(tip position and bucket angle, or the configuration) plus ``R`` on the configuration,
and ``r (u - u_ref)^2`` — but ``h`` is evaluated exactly at every iterate instead of
once along a predicted trajectory.

Constraints ``c <= 0`` per step, each in units of its limit, all of them *linear* in
``u`` and ``q`` (rows of :data:`INPUT_ROWS` on the inputs, :data:`STROKE_ROWS` on the states):

* pump flow ``sum_i max(a_ext,i u_i, -a_ret,i u_i) / Q_max - margin``, written as the
  16 linear rows of its sign patterns (``s_i = +a_ext,i`` or ``-a_ret,i``): the largest
  of them is the flow, so all 16 hold exactly when the flow limit does;
* power ``sum_i max(c+_i u_i, -c-_i u_i) / P_max - margin``, the same way
  (``HydraulicModel.power_coefficients`` at the measured pressures, held over the horizon);
* velocities ``+-u_i / v_max,i - 1`` (what binds is the swing's: a cylinder's velocity
  follows its bounded valve reference through the lag and cannot pass its limit);
* strokes ``(l - hi) / STROKE_UNIT``, ``(lo - l) / STROKE_UNIT`` on the cylinder states
  (the problem's bounds, recovery paths included).

The ramps (valve lag, swing acceleration) are bounds on the controls (:mod:`.inputs`),
not rows. Written with ``|.|`` or ``max`` instead, the rows have kinks where a velocity changes
sign; Gauss-Newton steps across them overshot and the solve stalled on the bench's cold
start. Linear rows make the merit piecewise quadratic in ``u`` but for the tip
kinematics, and their Gauss-Newton Hessians exact.
The augmented-Lagrangian term of a row with multiplier ``lam`` and penalty ``mu`` is
``(max(0, lam + mu c)^2 - lam^2) / (2 mu)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..problem import TrackingProblem

FloatArray = NDArray[np.float64]
Outputs = Callable[[FloatArray], tuple[FloatArray, FloatArray]]

#: rows this close to their limit (units of the limit) get curvature in the model even without a multiplier
AT_LIMIT = 1e-3
#: stroke rows are in centimetres: a tolerance of 1e-3 is 10 micrometres
STROKE_UNIT = 0.01
#: sign patterns of the four actuators (16, 4): +1 extending, -1 retracting
PATTERNS = 1.0 - 2.0 * ((np.arange(16)[:, None] >> np.arange(4)[None, :]) & 1)
#: input rows per step: 16 flow and 16 power patterns, +- four velocities
FLOW_POWER = slice(0, 32)
VELOCITY = slice(32, 40)
INPUT_ROWS = 40
#: stroke rows per state: upper bounds of the three cylinders, then lower bounds
STROKE_ROWS = 6


@dataclass
class Quadratic:
    """Gauss-Newton model of the merit around an iterate, per step.

    ``uu (N, 4, 4)``, ``u (N, 4)``: the terms in the velocities ``u_k`` (input cost,
    flow, power and velocity rows); ``qq (N, 4, 4)``, ``q (N, 4)``: the terms in the
    states ``q_1 .. q_N`` (tracking, stroke rows).
    """

    uu: FloatArray
    u: FloatArray
    qq: FloatArray
    q: FloatArray


@dataclass
class Point:
    """An iterate with what was evaluated there."""

    u: FloatArray  # (N, 4)
    q: FloatArray  # (N+1, 4)
    h: FloatArray  # (N, 4) outputs at q_1..q_N
    jac: FloatArray | None  # (N, 4, 4) their Jacobians (None: not evaluated)
    c_in: FloatArray  # (N, 40) input rows
    c_st: FloatArray  # (N, 6) stroke rows at q_1..q_N
    cost: float  # tracking and input cost
    merit: float  # cost plus the augmented-Lagrangian terms
    model: tuple[FloatArray, ...] | None = None  # the cost's Gauss-Newton terms, once computed
    w: FloatArray | None = None  # (N, 4) the controls the inputs come from


def penalty(c: FloatArray, lam: FloatArray, mu: FloatArray) -> FloatArray:
    """The augmented-Lagrangian terms of rows ``c`` (summed over the last two axes)."""
    shifted = np.maximum(lam + mu * c, 0.0)
    return np.sum((shifted**2 - lam**2) / (2.0 * mu), axis=(-2, -1))


def residual(c: FloatArray, lam: FloatArray, mu: FloatArray) -> float:
    """Largest ``|max(c, -lam / mu)|``: violation where ``c > 0``, complementarity where a multiplier is left."""
    return float(np.max(np.abs(np.maximum(c, -lam / mu)))) if c.size else 0.0


def _pair(values: FloatArray) -> FloatArray:
    """``(..., 4)`` -> ``(..., 8)``: the rows ``+x - 1`` and ``-x - 1``."""
    return np.concatenate([values - 1.0, -values - 1.0], axis=-1)


class Terms:
    """Values and derivatives of the cost and the constraint rows of one :class:`TrackingProblem`."""

    def __init__(self, problem: TrackingProblem, outputs: Outputs, length_min: FloatArray,
                 length_max: FloatArray):
        self.p = problem
        self._outputs = outputs
        self.length_min, self.length_max = length_min, length_max
        self.weight = problem.step_weight[1:]  # (N,) states q_1..q_N
        # flow and power patterns (32, 4) in units of the full limits, and their bounds (the margin)
        extend = np.stack([problem.area_extend / problem.flow_limit, problem.power_plus / problem.power_limit])
        retract = np.stack([problem.area_retract / problem.flow_limit, problem.power_minus / problem.power_limit])
        rows = np.where(PATTERNS[None] > 0, extend[:, None, :], -retract[:, None, :])  # (2, 16, 4)
        self.patterns = rows.reshape(32, 4)
        self.pattern_bound = np.repeat([problem.flow_max / problem.flow_limit,
                                        problem.power_max / problem.power_limit], 16)

    # ------------------------------------------------------------------ values

    def outputs(self, q: FloatArray, jacobian: bool = True) -> tuple[FloatArray, FloatArray | None]:
        """``h(q)`` (and ``dh/dq``) for states ``(..., 4)``; outside a stroke extended linearly from its end.

        The kinematics is defined within the strokes only; an iterate may lie just
        beyond one (a violated stroke row), where the first-order extension keeps the
        cost smooth and finite.
        """
        inside = q.copy()
        inside[..., 1:] = np.clip(q[..., 1:], self.length_min, self.length_max)
        h, jac = self._outputs(inside.reshape(-1, 4))
        h = h.reshape(q.shape)
        jac = jac.reshape(q.shape + (4,))
        h = h + np.einsum("...ij,...j->...i", jac, q - inside)
        return h, (jac if jacobian else None)

    def constraints(self, u: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Input rows ``(..., N, 40)`` and stroke rows ``(..., N, 6)`` at inputs ``u`` and states ``q``."""
        p = self.p
        c = np.empty(u.shape[:-1] + (INPUT_ROWS,))
        c[..., FLOW_POWER] = u @ self.patterns.T - self.pattern_bound
        c[..., VELOCITY] = _pair(u / p.velocity_max)
        lengths = q[..., 1:, 1:]
        strokes = np.concatenate([lengths - p.stroke_hi, p.stroke_lo - lengths], axis=-1) / STROKE_UNIT
        return c, strokes

    def cost(self, u: FloatArray, q: FloatArray, h: FloatArray) -> FloatArray:
        """Tracking and input cost (summed over steps; leading axes kept)."""
        p = self.p
        e = h - p.h_ref[1:]
        dq = q[..., 1:, :] - p.q_ref[1:]
        track = self.weight * (np.sum(p.output_weight * e**2, axis=-1) + np.sum(p.config_weight * dq**2, axis=-1))
        effort = np.sum(p.input_weight * (u - p.u_ref) ** 2, axis=(-2, -1))
        return np.sum(track, axis=-1) + effort

    def evaluate(self, u: FloatArray, q: FloatArray, lam: tuple[FloatArray, FloatArray],
                 mu: tuple[FloatArray, FloatArray], jacobian: bool = True) -> Point:
        """One iterate with outputs, constraint rows, cost and merit."""
        h, jac = self.outputs(q[1:], jacobian)
        c_in, c_st = self.constraints(u, q)
        cost = float(self.cost(u, q, h))
        return Point(u, q, h, jac, c_in, c_st, cost, cost + float(self.penalties(c_in, c_st, lam, mu)))

    @staticmethod
    def penalties(c_in: FloatArray, c_st: FloatArray, lam: tuple[FloatArray, FloatArray],
                  mu: tuple[FloatArray, FloatArray]) -> FloatArray:
        return penalty(c_in, lam[0], mu[0]) + penalty(c_st, lam[1], mu[1])

    # ------------------------------------------------------------------ derivatives

    def active(self, c_in: FloatArray, c_st: FloatArray, lam: tuple[FloatArray, FloatArray],
               mu: tuple[FloatArray, FloatArray]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Rows whose augmented-Lagrangian term is on (``lam + mu c > 0``)."""
        return lam[0] + mu[0] * c_in > 0.0, lam[1] + mu[1] * c_st > 0.0

    def modelled(self, c_in: FloatArray, c_st: FloatArray, lam: tuple[FloatArray, FloatArray],
                 mu: tuple[FloatArray, FloatArray]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        """Rows given curvature in the model: the active ones and those at their limit (``c > -AT_LIMIT``).

        A row just at its limit with no multiplier yet has no term at the iterate, so
        a model without it steps straight through it (on the bench's cold start, whose
        inputs are scaled onto the limits, the first full step doubled the flow).
        """
        on = self.active(c_in, c_st, lam, mu)
        return on[0] | (c_in > -AT_LIMIT), on[1] | (c_st > -AT_LIMIT)

    def _cost_model(self, x: Point) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Gauss-Newton terms of the tracking and input cost at ``x``: ``qq, q, u`` and the diagonal of ``uu``."""
        p = self.p
        assert x.jac is not None
        eye = np.arange(4)
        e = x.h - p.h_ref[1:]
        w2 = 2.0 * self.weight[:, None]
        wj = p.output_weight[:, None] * x.jac  # W J  (N, 4, 4)
        qq = w2[:, :, None] * np.einsum("kji,kjl->kil", x.jac, wj)
        qq[:, eye, eye] += w2 * p.config_weight
        gq = w2 * (np.einsum("kji,kj->ki", wj, e) + p.config_weight * (x.q[1:] - p.q_ref[1:]))
        return qq, gq, 2.0 * p.input_weight * (x.u - p.u_ref), 2.0 * p.input_weight

    def quadratic(self, x: Point, lam: tuple[FloatArray, FloatArray], mu: tuple[FloatArray, FloatArray],
                  active: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None) -> Quadratic:
        """Gradient and Gauss-Newton Hessian of the merit at ``x``, all steps in a few array operations.

        ``active`` (default: the rows active at ``x``) picks the piece of the piecewise
        quadratic row terms to model: a row modelled active contributes
        ``(lam + mu c) grad c`` and ``mu grad c grad c'`` even where it is not active at
        ``x`` (the step is predicted to make it so), an inactive one nothing.
        """
        p = self.p
        eye = np.arange(4)
        if x.model is None:
            x.model = self._cost_model(x)
        qq, gq, gu, diag = (a.copy() for a in x.model)
        if active is None:
            active = self.modelled(x.c_in, x.c_st, lam, mu)
        nu = np.where(active[0], np.maximum(lam[0] + mu[0] * x.c_in, 0.0), 0.0)  # multiplier estimates
        om = np.where(active[0], mu[0], 0.0)  # curvatures
        # flow and power patterns (dense rows)
        gu += nu[:, FLOW_POWER] @ self.patterns
        uu = np.einsum("kr,ri,rj->kij", om[:, FLOW_POWER], self.patterns, self.patterns)
        # velocities (diagonal)
        nv, ov = nu[:, VELOCITY], om[:, VELOCITY]
        gu += (nv[:, :4] - nv[:, 4:]) / p.velocity_max
        diag += (ov[:, :4] + ov[:, 4:]) / p.velocity_max**2
        uu[:, eye, eye] += diag
        # strokes on q_1..q_N (cylinders)
        ns = np.where(active[1], np.maximum(lam[1] + mu[1] * x.c_st, 0.0), 0.0)
        os_ = np.where(active[1], mu[1], 0.0)
        gq[:, 1:] += (ns[:, :3] - ns[:, 3:]) / STROKE_UNIT
        qq[:, eye[1:], eye[1:]] += (os_[:, :3] + os_[:, 3:]) / STROKE_UNIT**2
        return Quadratic(uu=uu, u=gu, qq=qq, q=gq)
