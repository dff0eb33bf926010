"""The MPC family's reference formulation: the ``osqp`` plugin's tracking QP written in cvxpy.

The same problem as ``osqp`` solves each tick — the :class:`~.problem.ProblemBuilder`'s
model (valve lag, swing acceleration), cost (tip or configuration space, linearised along
the prediction from the previous plan) and limits (flow, power at the measured pressures,
strokes with their recovery paths, velocities, ramps; the site's zones as soft rows,
:mod:`.zone_rows`) — written as readable cvxpy expressions with named constraints instead of
:mod:`.qp_layout`'s fixed sparsity pattern, :mod:`.assembly`'s slot maps and row scaling. It is where a researcher changes the
problem first (a new limit, another cost term) and checks the effect in closed loop,
before carrying the change into the fast build; and it is the tests' reference for that
build. It is set up anew every tick, so it is much slower (``docs/mpc.md``).

The solver is any cvxpy-installed one (config ``solver``, ``cvxpy.installed_solvers()``),
with ``solver_options`` passed on. A tick never raises: bad input, a failed or infeasible
solve give a safe stop with a reason code (:class:`~.result.MpcError`).
"""

from __future__ import annotations

import time as _time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from earthcut.model.hydraulics import split_velocity
from earthcut.model.lazy import lazy_module
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory

from .checked_tick import CheckedTickMpc
from .config import CvxpyMpcConfig  # re-exported: the plugin's settings live apart (config.py)
from .osqp_mpc import ACCEPT_LIMIT_EXCESS
from .problem import ProblemBuilder, TrackingProblem
from .result import LocalTrajectory, MpcError, MpcNote, MpcResult, safe_stop
from .tick_inputs import TickInputs
from .warm_start import rollout

cp = lazy_module("cvxpy")  # imported on first use: a mission check never loads it (model/lazy.py)


@dataclass
class Formulation:
    """One tick's problem in cvxpy: its variables and its constraints by name."""

    problem: Any  # cvxpy.Problem
    dx: Any  # (N+1, 4) states as deviations from the measured configuration, dx = q - q0
    u_plus: Any  # (N, 4) extending (positive) part of each step's velocity
    u_minus: Any  # (N, 4) retracting part: u = u_plus - u_minus
    constraints: dict[str, Any]


def formulate(p: TrackingProblem) -> Formulation:
    """The tracking QP of :mod:`.problem` in cvxpy, from a :class:`TrackingProblem`'s data."""
    n = p.steps
    h = p.step_lengths
    c = p.lead  # the end velocity's share of each step's displacement
    dx = cp.Variable((n + 1, 4), name="dx")
    u_plus = cp.Variable((n, 4), nonneg=True, name="u_plus")
    u_minus = cp.Variable((n, 4), nonneg=True, name="u_minus")
    u = u_plus - u_minus
    u_previous = cp.vstack([p.v0[None, :], u[:-1]])  # u_{k-1}, the measured velocity first
    q = p.q0 + dx

    # ------------------------------------------------------------------ constraints
    constraints = {
        "start": dx[0] == 0,
        # the valve lag, exactly: q_{k+1} = q_k + c_k u_k + (h_k - c_k) u_{k-1}
        "dynamics": dx[1:] == dx[:-1] + cp.multiply(c[:, None], u) + cp.multiply((h - c)[:, None], u_previous),
    }
    if np.all(np.isfinite(p.ramp_max)):
        # valve references within the velocity limits (cylinders), swing acceleration (swing)
        constraints["ramp"] = cp.abs(u - cp.multiply(p.ramp_gain, u_previous)) <= p.ramp_max
    if p.constrained:
        constraints.update({
            "flow": u_plus @ p.area_extend + u_minus @ p.area_retract <= p.flow_max,
            "power": u_plus @ p.power_plus + u_minus @ p.power_minus <= p.power_max,
            "velocity_plus": u_plus <= p.velocity_max,
            "velocity_minus": u_minus <= p.velocity_max,
            "stroke_lo": q[1:, 1:] >= p.stroke_lo,
            "stroke_hi": q[1:, 1:] <= p.stroke_hi,
        })
    slack_cost = 0.0
    rows = p.zones
    if p.constrained and rows is not None and rows.active:
        # the site's zones, soft (:mod:`.zone_rows`): g . q_k + slack >= lower at the active rows, slack >= 0
        active = np.argwhere(np.isfinite(rows.lower))  # (A, 2): knot and zone of each active row
        slack = cp.Variable(len(active), nonneg=True, name="zone_slack")
        states = q[rows.knots[active[:, 0]]]  # (A, 4)
        gradient = rows.gradient[active[:, 0], active[:, 1]]
        constraints["zones"] = cp.sum(cp.multiply(gradient, states), axis=1) + slack >= rows.lower[tuple(active.T)]
        slack_cost = p.zone_penalty * cp.sum(slack)

    # ------------------------------------------------------------------ cost
    # tracking error e_k = h(q_lin_k) + J_k (q_k - q_lin_k) - h(q_ref_k), weighted w_k W per step and output
    jacobian = sp.block_diag(list(p.jac), format="csr")
    offset = (p.h_lin + np.einsum("kij,kj->ki", p.jac, p.q0 - p.q_lin) - p.h_ref).ravel()
    error = jacobian @ cp.vec(dx, order="C") + offset
    error_weight = np.sqrt(np.outer(p.step_weight, p.output_weight)).ravel()
    regularization = np.sqrt(np.outer(p.step_weight, p.config_weight))
    r = p.input_weight
    tracking = cp.sum_squares(cp.multiply(error_weight, error))
    configuration = cp.sum_squares(cp.multiply(regularization, q - p.q_ref))
    # r (u - u_ref)^2 on the split, up to a constant: r (u+^2 + u-^2 - 2 u_ref (u+ - u-))
    inputs = cp.sum(cp.multiply(r, cp.square(u_plus) + cp.square(u_minus))) - 2 * cp.sum(cp.multiply(r * p.u_ref, u))
    problem = cp.Problem(cp.Minimize(tracking + configuration + inputs + slack_cost), list(constraints.values()))
    return Formulation(problem, dx, u_plus, u_minus, constraints)


class CvxpyMpc(CheckedTickMpc):
    """The ``osqp`` plugin's problem, formulated readably in cvxpy and solved by any installed solver."""

    name = "cvxpy"
    Config = CvxpyMpcConfig

    def __init__(self, machine: Machine, config: CvxpyMpcConfig | None = None):
        super().__init__(machine, config)
        cfg: CvxpyMpcConfig = self.config  # type: ignore[assignment]
        installed = cp.installed_solvers()
        if cfg.solver.upper() not in installed:
            raise ValueError(f"cvxpy solver {cfg.solver!r} is not installed (installed: {', '.join(installed)})")
        self.builder = ProblemBuilder(machine, cfg, constrained=True)
        #: the last plan: the prediction to linearise along, and the velocities when a tick gives none
        self._plan: LocalTrajectory | None = None
        #: the problem and formulation of the last tick (inspection, tests)
        self.last_problem: TrackingProblem | None = None
        self.last_formulation: Formulation | None = None

    # ------------------------------------------------------------------ family API

    def reset(self) -> None:
        super().reset()
        self._plan = None

    def keep_out(self, zones, base) -> None:
        """The zone rows ``osqp`` takes (:mod:`.zone_rows`), as named constraints."""
        self.builder.keep_out(zones, base)

    def _tick(self, times: np.ndarray, inputs: TickInputs, reference: Trajectory, t_ref: float,
              stop_args: dict, start: float) -> MpcResult:
        q0, v0 = inputs.q0, np.clip(inputs.v0, -self.builder.velocity_max, self.builder.velocity_max)
        problem = self.builder.build(times, q0, inputs.pressures, reference, t_ref,
                                     self._prediction(times, q0, v0), v0)
        return self._solve(problem, stop_args, start)

    def solve(self, problem: TrackingProblem) -> MpcResult:
        """Solve a prepared problem (e.g. another plugin's ``last_problem``); keeps the plan for the next tick."""
        start = _time.perf_counter()
        stop_args = self._stop_args(problem.time, problem.q0)
        try:
            return self._solve(problem, stop_args, start)
        except Exception as exc:
            return self._fail(stop_args, start, MpcError.UNKNOWN, f"{type(exc).__name__}: {exc}")

    def _prediction(self, times: np.ndarray, q0: np.ndarray, v0: np.ndarray) -> np.ndarray | None:
        """The previous plan's inputs carried over to ``times`` by step (as :class:`~.warm_start.WarmStarter`
        does for ``osqp``), rolled out from the measured state; None without a usable plan."""
        plan = self._plan
        if plan is None or not (plan.times[0] <= times[0] < plan.times[-1]):
            return None
        middle = 0.5 * (times[:-1] + times[1:])
        old = np.clip(np.searchsorted(plan.times, middle, side="right") - 1, 0, len(plan.u) - 1)
        return rollout(q0, plan.u[old], np.diff(times), v0, self.builder.time_constant)

    # ------------------------------------------------------------------ solve and result

    def _solve(self, problem: TrackingProblem, stop_args: dict, start: float) -> MpcResult:
        self.last_problem = problem
        cfg: CvxpyMpcConfig = self.config  # type: ignore[assignment]
        if not all(np.all(np.isfinite(a)) for a in (problem.jac, problem.h_lin, problem.h_ref, problem.power_plus,
                                                    problem.power_minus)):
            return self._fail(stop_args, start, MpcError.SOLVER_FAILED,
                              "problem data not finite (kinematics evaluated outside its range?)")
        if np.any(problem.stroke_lo > problem.stroke_hi):
            return self._fail(stop_args, start, MpcError.INFEASIBLE, "contradictory stroke bounds")
        formulation = self.last_formulation = formulate(problem)
        solve_start = _time.perf_counter()
        try:
            with warnings.catch_warnings():  # cvxpy: "expressions that don't support CPP backend", ...
                warnings.simplefilter("ignore", UserWarning)
                formulation.problem.solve(solver=cfg.solver.upper(), **cfg.solver_options)
        except cp.SolverError as exc:
            return self._fail(stop_args, start, MpcError.SOLVER_FAILED, f"{cfg.solver} failed: {exc}",
                              solver_status="solver_error")
        status = str(formulation.problem.status)
        stats = formulation.problem.solver_stats
        details = dict(solver_status=status, iterations=int(getattr(stats, "num_iters", 0) or 0),
                       solve_ms=(_time.perf_counter() - solve_start) * 1e3)
        if status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            return self._fail(stop_args, start, MpcError.INFEASIBLE, f"QP infeasible ({status})", **details)
        up, um = formulation.u_plus.value, formulation.u_minus.value
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or up is None or um is None \
                or not (np.all(np.isfinite(up)) and np.all(np.isfinite(um))):
            return self._fail(stop_args, start, MpcError.SOLVER_FAILED, f"solver failed ({status})", **details)
        return self._result(problem, up, um, status == cp.OPTIMAL, stop_args, start, details)

    def _result(self, problem: TrackingProblem, up: np.ndarray, um: np.ndarray, accurate: bool, stop_args: dict,
                start: float, details: dict) -> MpcResult:
        """The plan and command from the solver's split velocities (as ``osqp`` builds them)."""
        upper = problem.velocity_max if problem.constrained else np.inf
        up, um = np.clip(up, 0.0, upper), np.clip(um, 0.0, upper)  # the solver keeps the bounds to its tolerance
        u = up - um
        q = rollout(problem.q0, u, problem.step_lengths, problem.v0, problem.time_constant)
        flow_use = (up @ problem.area_extend + um @ problem.area_retract) / problem.flow_limit
        power_use = (up @ problem.power_plus + um @ problem.power_minus) / problem.power_limit
        trajectory = LocalTrajectory(problem.times, q, u, np.vstack([problem.v0[None, :], u]), problem.time_constant)
        command = trajectory.mean_input(self.config.tick)
        notes = list(problem.notes)
        if problem.constrained:
            command = self._guard_strokes(problem, np.clip(command, -problem.velocity_max, problem.velocity_max))
        if not accurate:
            excess = self._command_excess(problem, command)
            if excess > 0.0:
                return self._fail(stop_args, start, MpcError.SOLVER_FAILED,
                                  f"{details['solver_status']} with a command that breaks the limits "
                                  f"(excess {excess:.3g})", **details)
            notes.append(MpcNote.INACCURATE)
        if problem.constrained and max(flow_use.max(), power_use.max()) >= self.config.limit_margin - 1e-3:
            notes.append(MpcNote.LIMITS_ACTIVE)
        self._plan = trajectory
        return MpcResult(ok=True, code=MpcError.NONE, reason="", trajectory=trajectory, command=command,
                         hold=self.config.tick, flow_use=flow_use, power_use=power_use, notes=tuple(notes),
                         step_ms=(_time.perf_counter() - start) * 1e3, **details)

    def _fail(self, stop_args: dict, start: float, code: MpcError, reason: str, **info) -> MpcResult:
        """A safe stop; the next tick linearises along its reference."""
        self._plan = None
        return safe_stop(**stop_args, code=code, reason=reason, step_ms=(_time.perf_counter() - start) * 1e3,
                         **info)

    def _command_excess(self, problem: TrackingProblem, command: np.ndarray) -> float:
        """How far an inaccurate solve's command (its valve opening at the tick's end, through the lag) breaks
        the velocity, flow or power limit beyond what ``osqp`` tolerates (0: it does not)."""
        opening = command
        if problem.time_constant > 0.0:
            e = float(np.exp(-self.config.tick / problem.time_constant))
            opening = (1.0 - e) * command + e * problem.v0
        plus, minus = split_velocity(opening)
        excess = max(float(problem.area_extend @ plus + problem.area_retract @ minus) / problem.flow_max,
                     float(problem.power_plus @ plus + problem.power_minus @ minus) / problem.power_max,
                     float(np.max(np.abs(command) / problem.velocity_max))) - 1.0
        return max(0.0, excess - ACCEPT_LIMIT_EXCESS) if problem.constrained else 0.0
