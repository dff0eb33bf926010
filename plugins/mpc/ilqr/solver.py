"""iLQR inside an augmented-Lagrangian loop: one tick's constrained solve.

Outer loop (Powell-Hestenes-Rockafellar for inequalities): minimise cost + ``sum
(max(0, lam + mu c)^2 - lam^2) / (2 mu)`` over the controls with iLQR until an
iteration gains nothing more, then ``lam <- max(0, lam + mu c)`` and ``mu <- growth *
mu`` on rows still violated, until every row's residual ``|max(c, -lam/mu)|``
(violation, or a multiplier left on a row that is not active) is within
``constraint_tolerance``. Multipliers are updated only after a finished inner solve:
updated from an unfinished one (violations of 100 % and more in mid-solve plans) they
grew to 100 times the QP's duals within a few ticks and the plans stalled.

Controls are the valve references ``w`` in ``[-1, 1]`` (:mod:`.inputs`): the ramp
limits (valve lag, swing acceleration) are bounds, kept by the backward pass.

Inner loop (iLQR, Gauss-Newton, bounded controls as in control-limited DDP):
derivatives of the merit for all steps at once (:class:`~.terms.Terms`), the backward
pass (:mod:`.backward`, which clamps controls at their bounds), the forward pass for
all step lengths at once, then the line search on the exact merit — the full step
first (its outputs and Jacobians then serve the next iteration), else the shorter ones
in one kinematics call, which gives their Jacobians too (the step taken is then the next
point as it stands). States are always the rollout of the velocities, so the dynamics
hold exactly. The passes' dynamics are built once per step grid and kept (:class:`AlIlqr`).

Real-time iteration: a tick runs at most ``max_iterations`` LQ steps. The row terms
are piecewise quadratic — a row's term switches on where ``lam + mu c > 0`` — and a
model knows only the rows on at its iterate, so from a cold start an active set that
spans many steps (the pump flow at its limit over a whole dig) is found over several
iterations; an unfinished solve is used (the plugin scales its command onto the
limits) and the next tick continues from it with its multipliers, so the active set
carries over and a warm tick only has the horizon's new end and the new measurement
to absorb.

Warm start: the previous tick's controls and multipliers carried over by index onto
the new step grid (aligned to machine time, like ``osqp``'s), multipliers of per-step
rows rescaled with the step length as the weights are; penalties restart at
``penalty_initial``. Without one: the reference rates scaled per step into the flow,
power and velocity limits and followed as closely as the ramps allow, and zero
multipliers.

Zone rows (``problem.zones``: :mod:`..zone_rows`, linearised by the plugin along the rollout of
the start, :meth:`AlIlqr.start` and :meth:`AlIlqr.rollout`) are a third group of rows on the
states at the zone knots, in units of :data:`~.terms.ZONE_UNIT`. Their multipliers are carried over
in machine time (interpolated between the previous tick's knots, which a 0.1 s tick moves by 2.5
steps), zero where a row is left out or where the number of zones changed, at the cap where the
start breaks the row (as ``osqp``'s warm start puts a broken row's dual at its slack's penalty),
and capped at ``zone_penalty``: that bounds a soft row's dual in the QP, and a row the start
cannot keep (inside a margin already) would otherwise take its multiplier up with the penalty,
10 times an update, and carry it into the next ticks, pushing a plan that is out by then on away
from the zone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..problem import TrackingProblem
from .backward import BoxDdp
from .config import IlqrAlConfig
from .inputs import ValveInputs
from .terms import INPUT_ROWS, STROKE_ROWS, ZONE_UNIT, Outputs, Point, Terms, residual

FloatArray = NDArray[np.float64]

#: least share of the predicted decrease a step must achieve, and the step lengths tried (full first)
ACCEPT = 1e-4
STEPS = np.array([1.0, 0.5, 0.25, 0.1, 0.03])
#: Levenberg-Marquardt schedule: factor after a full step, after a shorter one, after none; bounds.
#: Undamped (0), the full step from the bench's cold start raised the merit 800-fold: the feedback
#: of the free valve references, stiff with the flow rows' penalty, threw 30-50 of them against
#: their bounds in the forward pass; damped by 10 the full step was taken from the second iteration.
DAMPING_DOWN, DAMPING_UP, DAMPING_FAIL = 0.5, 4.0, 10.0
DAMPING_MIN, DAMPING_MAX = 1e-2, 1e4
#: step grids whose dynamics are kept (a tick's grid repeats every few ticks)
DYNAMICS_KEPT = 8


class SolveFailed(RuntimeError):
    """The solve produced no usable iterate (non-finite values, a failed factorisation)."""


@dataclass(frozen=True)
class Iterate:
    """Controls and multipliers of a solve on its step grid (what the next tick starts from)."""

    times: FloatArray  # (N+1,)
    w: FloatArray  # (N, 4) valve references in [-1, 1]
    lam_in: FloatArray  # (N, 40)
    lam_st: FloatArray  # (N, 6)
    lam_zn: FloatArray | None = None  # (K, Z) zone rows' multipliers (None: no zones)
    zone_times: FloatArray | None = None  # (K,) machine times of their knots


@dataclass(frozen=True)
class Outcome:
    """A finished solve."""

    u: FloatArray  # (N, 4)
    q: FloatArray  # (N+1, 4)
    iterate: Iterate
    converged: bool
    iterations: int  # LQ steps
    outer: int  # multiplier updates + 1
    violation: float  # largest row value (units of the limit; strokes in cm), 0 if none
    residual: float


def shift(previous: Iterate | None, times: FloatArray) -> Iterate | None:
    """``previous`` carried over to the step ``times``; None if there is none or it does not cover them."""
    if previous is None or not (previous.times[0] <= times[0] < previous.times[-1]):
        return None
    n = len(times) - 1
    middle = 0.5 * (times[:-1] + times[1:])
    old = np.clip(np.searchsorted(previous.times, middle, side="right") - 1, 0, n - 1)
    scale = (np.diff(times) / np.diff(previous.times)[old])[:, None]
    return Iterate(times, previous.w[old], scale * previous.lam_in[old], scale * previous.lam_st[old],
                   previous.lam_zn, previous.zone_times)  # (zone rows: mapped in time by AlIlqr.start)


def zone_multipliers(problem: TrackingProblem, previous: Iterate | None) -> FloatArray | None:
    """The zone rows' multipliers (K, Z) for ``problem`` from ``previous``'s, linear in machine time between its
    knots (held beyond them); zero where a row is left out, all zero without previous ones for as many zones."""
    rows = problem.zones
    if rows is None:
        return None
    lam = np.zeros(rows.lower.shape)
    old = None if previous is None else previous.lam_zn
    if old is not None and previous.zone_times is not None and old.shape[1] == lam.shape[1] and len(old):
        t_old, t_new = previous.zone_times, problem.times[rows.knots]
        if len(t_old) == 1:
            lam[:] = old[0]
        else:
            j = np.clip(np.searchsorted(t_old, t_new), 1, len(t_old) - 1)
            share = np.clip((t_new - t_old[j - 1]) / (t_old[j] - t_old[j - 1]), 0.0, 1.0)[:, None]
            lam = (1.0 - share) * old[j - 1] + share * old[j]
    # a row the start breaks starts at the cap, as osqp's warm start puts its dual at the slack's penalty: it pulls
    # at once (from zero, swing_across kept -0.04 m beyond the margin after 0.5 s, against +0.09 m)
    lam = np.where(rows.clearance < 0.0, ZONE_UNIT * problem.zone_penalty, lam)
    return np.where(np.isfinite(rows.lower), lam, 0.0)


def cold_controls(problem: TrackingProblem, inputs: ValveInputs) -> FloatArray:
    """Controls following the reference rates, scaled per step into the flow, power and velocity limits,
    as closely as the ramps let them (cold start only: a loop over the steps, about 1 ms)."""
    u = problem.u_ref
    plus, minus = np.maximum(u, 0.0), np.maximum(-u, 0.0)
    flow = plus @ problem.area_extend + minus @ problem.area_retract
    power = plus @ problem.power_plus + minus @ problem.power_minus
    with np.errstate(divide="ignore"):
        scale = np.minimum.reduce([np.ones(len(u)), problem.flow_max / flow, problem.power_max / power,
                                   np.min(problem.velocity_max / np.abs(u), axis=1)])
    target = u * scale[:, None]
    w = np.empty_like(target)
    v = problem.v0.copy()
    for k in range(len(target)):
        w[k] = np.clip((target[k] - inputs.gain[k] * v) / inputs.scale[k], -1.0, 1.0)
        v = inputs.gain[k] * v + inputs.scale[k] * w[k]
    return w


class AlIlqr:
    """Solves one :class:`TrackingProblem` with iLQR under an augmented Lagrangian."""

    def __init__(self, config: IlqrAlConfig, outputs: Outputs, length_min: FloatArray, length_max: FloatArray):
        self.config = config
        self.outputs = outputs
        self.length_min, self.length_max = length_min, length_max
        #: Levenberg-Marquardt damping of the controls' curvature, adapted per iteration, kept across ticks
        self.damping = config.damping_initial
        #: the passes' dynamics of recent step grids, by their coefficients (to 1e-12: the grid's step
        #: lengths are differences of machine times and differ by rounding from tick to tick; with a
        #: 0.1 s tick and 0.04 s steps there are two grids, the first step 0.04 or 0.02 s long)
        self._ddp: dict[bytes, BoxDdp] = {}

    def _dynamics(self, lead: FloatArray, trail: FloatArray, gain: FloatArray, scale: FloatArray) -> BoxDdp:
        """The :class:`BoxDdp` of these dynamics, built once (about 0.2 ms) and kept for the next ticks.

        A kept one may differ from the tick's own coefficients by rounding (1e-15): it is the
        passes' linear model, and the merit is always evaluated on the exact rollout."""
        key = b"".join(np.round(a, 12).tobytes() for a in (lead, trail, gain, scale))
        ddp = self._ddp.get(key)
        if ddp is None:
            if len(self._ddp) >= DYNAMICS_KEPT:
                self._ddp.pop(next(iter(self._ddp)))
            ddp = self._ddp[key] = BoxDdp(lead, trail, gain, scale)
        return ddp

    def start(self, problem: TrackingProblem, previous: Iterate | None, inputs: ValveInputs | None = None
              ) -> Iterate:
        """The iterate a solve of ``problem`` starts from: ``previous`` (already shifted onto its grid, controls
        clipped to the box, zone multipliers mapped onto the problem's zone rows: :func:`zone_multipliers`) or the
        cold start. A problem without zone rows passes ``previous``'s on as they are (the plugin starts from the
        controls before it linearises the rows, then solves the problem with them from this)."""
        n = problem.steps
        if previous is None:
            w = cold_controls(problem, ValveInputs(problem) if inputs is None else inputs)
            lam_in, lam_st = np.zeros((n, INPUT_ROWS)), np.zeros((n, STROKE_ROWS))
        else:
            w, lam_in, lam_st = np.clip(previous.w, -1.0, 1.0), previous.lam_in, previous.lam_st
        if problem.zones is None:
            lam_zn, knots = (None, None) if previous is None else (previous.lam_zn, previous.zone_times)
        else:
            lam_zn, knots = zone_multipliers(problem, previous), problem.times[problem.zones.knots]
        return Iterate(problem.times, w, lam_in, lam_st, lam_zn, knots)

    def rollout(self, problem: TrackingProblem, w: FloatArray) -> FloatArray:
        """States (N+1, 4) of controls ``w`` from the problem's start (the zone rows are linearised along them)."""
        return self._states(problem, ValveInputs(problem).velocities(w))

    def solve(self, problem: TrackingProblem, start: Iterate | None) -> Outcome:
        cfg = self.config
        n = problem.steps
        terms = Terms(problem, self.outputs, self.length_min, self.length_max)
        inputs = ValveInputs(problem)
        ddp = self._dynamics(problem.lead, problem.step_lengths - problem.lead, inputs.gain, inputs.scale)
        first = self.start(problem, start, inputs)
        w, lam = first.w, (first.lam_in, first.lam_st)
        mu = (np.full((n, INPUT_ROWS), cfg.penalty_initial), np.full((n, STROKE_ROWS), cfg.penalty_initial))
        if problem.zones is not None:  # the zone rows: a third group
            lam, mu = lam + (first.lam_zn,), mu + (np.full(first.lam_zn.shape, cfg.penalty_initial),)
        x = self._point(terms, inputs, problem, w, lam, mu)
        iterations = outer = 0
        converged = settled = False
        res = np.inf
        while iterations < cfg.max_iterations:
            iterations += 1
            x, settled = self._iterate(terms, inputs, ddp, problem, x, lam, mu)
            if not settled:
                continue
            # the inner problem is solved for these multipliers and penalties: done, or update them
            res = max(residual(c, m_lam, m_mu) for c, m_lam, m_mu in zip(self._rows(x), lam, mu))
            if res <= cfg.constraint_tolerance:
                converged = True
                break
            if outer >= cfg.max_outer:
                break
            lam, mu = self._update(x, lam, mu, ZONE_UNIT * problem.zone_penalty)
            outer += 1
            settled = False
            x.merit = x.cost + float(terms.penalties(x.c_in, x.c_st, lam, mu, x.c_zn))
        violation = max(0.0, *(float(c.max()) for c in self._rows(x) if c.size))
        if settled and not converged:  # the last inner solve finished: the next tick starts from its update
            lam = self._update(x, lam, mu, ZONE_UNIT * problem.zone_penalty)[0]
        assert x.w is not None
        return Outcome(x.u, x.q, Iterate(problem.times, x.w, lam[0], lam[1],
                                              lam[2] if len(lam) > 2 else None, first.zone_times), converged,
                       iterations, outer + 1, violation, res)

    # ------------------------------------------------------------------ parts

    @staticmethod
    def _states(problem: TrackingProblem, u: FloatArray) -> FloatArray:
        """States ``(..., N+1, 4)`` of velocities ``(..., N, 4)`` from the measured start (any leading axes)."""
        trail = problem.step_lengths - problem.lead
        moves = problem.lead[:, None] * u  # q_{k+1} - q_k = c_k u_k + e_k u_{k-1}
        moves[..., 1:, :] += trail[1:, None] * u[..., :-1, :]
        moves[..., 0, :] += trail[0] * problem.v0
        moves[..., 0, :] += problem.q0
        q = np.empty(u.shape[:-2] + (len(problem.times), 4))
        q[..., 0, :] = problem.q0
        np.cumsum(moves, axis=-2, out=q[..., 1:, :])
        return q

    def _point(self, terms: Terms, inputs: ValveInputs, problem: TrackingProblem, w: FloatArray, lam, mu
               ) -> Point:
        u = inputs.velocities(w)
        x = terms.evaluate(u, self._states(problem, u), lam, mu)
        x.w = w
        self._check(x)
        return x

    @staticmethod
    def _check(x: Point) -> None:
        if not (np.isfinite(x.merit) and np.all(np.isfinite(x.u)) and np.all(np.isfinite(x.h))
                and (x.jac is None or np.all(np.isfinite(x.jac)))):
            raise SolveFailed("non-finite cost, outputs or Jacobians (kinematics outside its range?)")

    def _iterate(self, terms: Terms, inputs: ValveInputs, ddp: BoxDdp, problem: TrackingProblem, x: Point,
                 lam, mu) -> tuple[Point, bool]:
        """One iLQR iteration from ``x``: backward pass, forward pass and line search. Returns the new
        point and whether the inner loop has converged (nothing left to gain)."""
        cfg = self.config
        assert x.w is not None
        policy = ddp.backward(terms.quadratic(x, lam, mu), x.w, self.damping)
        if 0.0 <= -policy.expected <= cfg.cost_tolerance * max(x.cost, 1.0):
            return x, True
        ws = ddp.forward(policy, x.w, STEPS)
        if float(np.max(np.abs(ws[0] - x.w))) <= cfg.step_tolerance:
            return x, True
        need = np.maximum(-ACCEPT * STEPS * policy.expected, 0.0)  # decrease each step length must achieve
        full = self._point(terms, inputs, problem, ws[0], lam, mu)
        if x.merit - full.merit >= need[0]:
            self.damping = max(self.damping * DAMPING_DOWN, DAMPING_MIN)
            # a step that gains next to nothing leaves the inner problem as solved as it needs to be
            return full, x.merit - full.merit <= cfg.cost_tolerance * max(x.cost, 1.0)
        # shorter steps, all in one batch; the kinematics gives the Jacobians with the outputs, so the
        # step taken is the next point as it stands (no second evaluation)
        us = inputs.velocities(ws[1:])
        qs = self._states(problem, us)
        hs, jacs = terms.outputs(qs[:, 1:])
        c_in, c_st = terms.constraints(us, qs)
        c_zn = terms.zone_values(qs)
        costs = terms.cost(us, qs, hs)
        merits = costs + terms.penalties(c_in, c_st, lam, mu, c_zn)
        ok = (x.merit - merits >= need[1:]) & (merits < x.merit)
        if not ok.any():
            # no step length achieves a decrease: damp harder and try again, unless damped out already
            stuck = self.damping >= DAMPING_MAX
            self.damping = min(self.damping * DAMPING_FAIL, DAMPING_MAX)
            return x, stuck
        self.damping = min(self.damping * DAMPING_UP, DAMPING_MAX)
        i = int(np.argmax(ok))
        taken = Point(us[i], qs[i], hs[i], jacs[i], c_in[i], c_st[i], float(costs[i]), float(merits[i]), w=ws[1 + i],
                      c_zn=None if c_zn is None else c_zn[i])
        self._check(taken)
        return taken, False

    @staticmethod
    def _rows(x: Point) -> tuple[FloatArray, ...]:
        """The point's row groups, as the multipliers and penalties are grouped: input, stroke (and zone) rows."""
        return (x.c_in, x.c_st) if x.c_zn is None else (x.c_in, x.c_st, x.c_zn)

    def _update(self, x: Point, lam, mu, zone_cap: float = np.inf):
        """Multiplier and penalty update after an outer iteration (zone multipliers at most ``zone_cap``)."""
        cfg = self.config
        rows = self._rows(x)
        lam = tuple(np.maximum(m_lam + m_mu * c, 0.0) for c, m_lam, m_mu in zip(rows, lam, mu))
        if len(lam) > 2:
            lam = lam[:2] + (np.minimum(lam[2], zone_cap),)
        tol = cfg.constraint_tolerance
        mu = tuple(np.where(c > tol, np.minimum(m * cfg.penalty_growth, cfg.penalty_max), m)
                   for c, m in zip(rows, mu))
        return lam, mu
