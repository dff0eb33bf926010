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
  (the problem's bounds, recovery paths included);
* with the site's zones (``problem.zones``, :mod:`..zone_rows`), one row per zone at each zone
  knot ``k``: ``(lower - g . q_k) / ZONE_UNIT``, the clearance short of margin and buffer by the
  linearised row (``-inf``: a row left out, its term zero). They are the ``osqp`` plugin's soft rows; the
  augmented Lagrangian's penalty stands in for the QP's slack (a row the start cannot keep
  pushes the plan out, it does not make the tick fail).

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
#: zone rows' unit [m]: with ``penalty_initial`` (1e5 per unit squared) a row a metre short pulls about as hard
#: as the QP's exact penalty (1e6 per metre). In centimetres (as strokes) or metres the swing_across start, 1.2 m
#: inside a margin, left it after 0.6-0.7 s against 0.5 s (the centimetres' plans ran 60-70 % over the flow limit
#: and their commands were scaled down onto it; in metres the plans stood 0.3-0.6 m off the margin later on)
ZONE_UNIT = 0.3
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
    c_zn: FloatArray | None = None  # (K, Z) zone rows at the zone knots (None: the problem has none)


def penalty(c: FloatArray, lam: FloatArray, mu: FloatArray) -> FloatArray:
    """The augmented-Lagrangian terms of rows ``c`` (summed over the last two axes)."""
    shifted = mu * c
    shifted += lam
    np.maximum(shifted, 0.0, out=shifted)
    shifted *= shifted
    shifted -= lam * lam
    shifted /= mu
    return 0.5 * np.sum(shifted, axis=(-2, -1))


def residual(c: FloatArray, lam: FloatArray, mu: FloatArray) -> float:
    """Largest ``|max(c, -lam / mu)|``: violation where ``c > 0``, complementarity where a multiplier is left."""
    return float(np.max(np.abs(np.maximum(c, -lam / mu)))) if c.size else 0.0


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
        # all input rows as linear rows c = u R' - b (40, 4): the patterns, then +-u / v_max; their
        # Gauss-Newton curvatures R_r R_r' flattened (40, 16), so that a step's terms are two products
        scaled = np.diag(1.0 / problem.velocity_max)
        self.input_rows = np.concatenate([self.patterns, scaled, -scaled])
        self._input_rows_t = np.ascontiguousarray(self.input_rows.T)
        self.input_bound = np.concatenate([self.pattern_bound, np.ones(8)])
        self._input_curvature = (self.input_rows[:, :, None] * self.input_rows[:, None, :]).reshape(INPUT_ROWS, 16)
        # the stroke rows the same way, on the states: c = q S' + offset (6, 4), per step's bounds
        stroke = np.zeros((STROKE_ROWS, 4))
        stroke[np.arange(3), 1 + np.arange(3)] = 1.0 / STROKE_UNIT
        stroke[3 + np.arange(3), 1 + np.arange(3)] = -1.0 / STROKE_UNIT
        self.stroke_rows = stroke
        self._stroke_rows_t = np.ascontiguousarray(stroke.T)
        self._stroke_offset = np.concatenate([-problem.stroke_hi, problem.stroke_lo], axis=-1) / STROKE_UNIT
        self._stroke_curvature = (stroke[:, :, None] * stroke[:, None, :]).reshape(STROKE_ROWS, 16)
        # the input cost r (u - u_ref)^2 per step: its weights flattened, its curvature 2 r (diagonal)
        self._input_weight = problem.input_weight.ravel()
        self._input_curvature_diag = np.zeros((problem.steps, 16))
        self._input_curvature_diag[:, ::5] = 2.0 * problem.input_weight
        # the zone rows (if any): c = lower - g . q_k at the knots, rows of q_1..q_N at knot - 1
        zones = problem.zones
        self.zoned = zones is not None
        if zones is not None:
            self.zone_at = zones.knots - 1
            self.zone_gradient = zones.gradient / ZONE_UNIT  # (K, Z, 4): dc/dq = -gradient
            self.zone_lower = zones.lower / ZONE_UNIT
            self._zone_curvature = np.einsum("kzi,kzj->kzij", self.zone_gradient, self.zone_gradient).reshape(
                zones.lower.shape + (16,))

    # ------------------------------------------------------------------ values

    def outputs(self, q: FloatArray, jacobian: bool = True) -> tuple[FloatArray, FloatArray | None]:
        """``h(q)`` (and ``dh/dq``) for states ``(..., 4)``; outside a stroke extended linearly from its end.

        The kinematics is defined within the strokes only; an iterate may lie just
        beyond one (a violated stroke row), where the first-order extension keeps the
        cost smooth and finite.
        """
        inside = q.copy()
        np.clip(q[..., 1:], self.length_min, self.length_max, out=inside[..., 1:])
        h, jac = self._outputs(inside.reshape(-1, 4))
        h = h.reshape(q.shape)
        jac = jac.reshape(q.shape + (4,))
        beyond = q - inside
        if beyond.any():
            h = h + np.einsum("...ij,...j->...i", jac, beyond)
        return h, (jac if jacobian else None)

    def constraints(self, u: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Input rows ``(..., N, 40)`` and stroke rows ``(..., N, 6)`` at inputs ``u`` and states ``q``."""
        c = u @ self._input_rows_t
        c -= self.input_bound
        strokes = q[..., 1:, :] @ self._stroke_rows_t
        strokes += self._stroke_offset
        return c, strokes

    def zone_values(self, q: FloatArray) -> FloatArray | None:
        """Zone rows ``(..., K, Z)`` at states ``(..., N+1, 4)``, in ``ZONE_UNIT`` (None: the problem has no zones)."""
        if not self.zoned:
            return None
        return self.zone_lower - np.einsum("kzj,...kj->...kz", self.zone_gradient, q[..., self.zone_at + 1, :])

    def cost(self, u: FloatArray, q: FloatArray, h: FloatArray) -> FloatArray:
        """Tracking and input cost (summed over steps; leading axes kept)."""
        p = self.p
        e = h - p.h_ref[1:]
        e *= e
        dq = q[..., 1:, :] - p.q_ref[1:]
        dq *= dq
        du = u - p.u_ref
        du *= du
        return ((e @ p.output_weight + dq @ p.config_weight) @ self.weight
                + du.reshape(du.shape[:-2] + (-1,)) @ self._input_weight)

    def evaluate(self, u: FloatArray, q: FloatArray, lam: tuple[FloatArray, ...],
                 mu: tuple[FloatArray, ...], jacobian: bool = True) -> Point:
        """One iterate with outputs, constraint rows, cost and merit (``lam``, ``mu``: per row group, input, stroke
        and, with zones, zone rows)."""
        h, jac = self.outputs(q[1:], jacobian)
        c_in, c_st = self.constraints(u, q)
        c_zn = self.zone_values(q)
        cost = float(self.cost(u, q, h))
        return Point(u, q, h, jac, c_in, c_st, cost, cost + float(self.penalties(c_in, c_st, lam, mu, c_zn)),
                     c_zn=c_zn)

    @staticmethod
    def penalties(c_in: FloatArray, c_st: FloatArray, lam: tuple[FloatArray, ...], mu: tuple[FloatArray, ...],
                  c_zn: FloatArray | None = None) -> FloatArray:
        """The rows' augmented-Lagrangian terms; the zone rows' (``lam[2]``, ``mu[2]``) where ``c_zn`` is given."""
        total = penalty(c_in, lam[0], mu[0]) + penalty(c_st, lam[1], mu[1])
        return total if c_zn is None else total + penalty(c_zn, lam[2], mu[2])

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
        """Gauss-Newton terms of the tracking and input cost at ``x``: ``qq`` (flattened, ``(N, 16)``),
        ``q``, ``u`` and ``uu`` (diagonal, constant, flattened, ``(N, 16)``)."""
        p = self.p
        assert x.jac is not None
        e = x.h - p.h_ref[1:]
        w2 = 2.0 * self.weight[:, None]
        wj = (w2 * p.output_weight)[:, :, None] * x.jac  # 2 w_k W J  (N, 4, 4)
        qq = (x.jac.transpose(0, 2, 1) @ wj).reshape(-1, 16)
        wc = w2 * p.config_weight
        qq[:, ::5] += wc  # the diagonal
        gq = np.einsum("kji,kj->ki", wj, e) + wc * (x.q[1:] - p.q_ref[1:])
        return qq, gq, 2.0 * p.input_weight * (x.u - p.u_ref), self._input_curvature_diag

    def quadratic(self, x: Point, lam: tuple[FloatArray, ...], mu: tuple[FloatArray, ...],
                  active: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None) -> Quadratic:
        """Gradient and Gauss-Newton Hessian of the merit at ``x``, all steps in a few array operations.

        ``active`` (default: the rows active at ``x``) picks the piece of the piecewise
        quadratic row terms to model: a row modelled active contributes
        ``(lam + mu c) grad c`` and ``mu grad c grad c'`` even where it is not active at
        ``x`` (the step is predicted to make it so), an inactive one nothing.
        """
        if x.model is None:
            x.model = self._cost_model(x)
        qq, gq, gu, uu = x.model
        shifted = (lam[0] + mu[0] * x.c_in, lam[1] + mu[1] * x.c_st)
        if active is None:  # as modelled(), from the shifted rows already at hand; an inactive row's
            # shifted value is <= 0, so its multiplier estimate max(shifted, 0) is zero already
            active = (shifted[0] > 0.0) | (x.c_in > -AT_LIMIT), (shifted[1] > 0.0) | (x.c_st > -AT_LIMIT)
            nu, ns = np.maximum(shifted[0], 0.0), np.maximum(shifted[1], 0.0)  # multiplier estimates
        else:
            nu = np.where(active[0], np.maximum(shifted[0], 0.0), 0.0)
            ns = np.where(active[1], np.maximum(shifted[1], 0.0), 0.0)
        om, os_ = mu[0] * active[0], mu[1] * active[1]  # curvatures
        # every row linear, c = R z - b: gradient nu R, curvature sum_r om_r R_r R_r'
        gu = gu + nu @ self.input_rows
        uu = (om @ self._input_curvature + uu).reshape(-1, 4, 4)
        gq = gq + ns @ self.stroke_rows
        qq = (os_ @ self._stroke_curvature + qq).reshape(-1, 4, 4)
        if x.c_zn is not None:  # the zone rows at their knots, modelled as the default picks (any ``active`` aside)
            shifted_zn = lam[2] + mu[2] * x.c_zn
            on = (shifted_zn > 0.0) | (x.c_zn > -AT_LIMIT)
            gq[self.zone_at] -= np.einsum("kz,kzj->kj", np.maximum(shifted_zn, 0.0), self.zone_gradient)
            qq[self.zone_at] += np.einsum("kz,kzi->ki", mu[2] * on, self._zone_curvature).reshape(-1, 4, 4)
        return Quadratic(uu=uu, u=gu, qq=qq, q=gq)
