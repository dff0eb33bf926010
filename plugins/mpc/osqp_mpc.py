"""The paper's local planner (section VI-B) as a sparse QP solved by OSQP each tick.

The QP (see :mod:`.problem` for the model, cost and constraints and :mod:`.qp_layout`
for its layout) is set up once; each tick only its values change: the cost is
re-linearised along the predicted trajectory, the power rows take the measured
pressures and the bounds the measured state and actuator velocities (where the
valve-lag prediction starts), all written in place into the fixed
CSC patterns and passed to ``OSQP.update``, followed by a warm start from the
shifted previous solution. OSQP then refactorises numerically (no symbolic work)
and iterates from the warm start. With a site's zones (:meth:`OsqpMpc.keep_out`) the layout
gains soft zone rows (:mod:`.zone_rows`) and is set up once more.
"""

from __future__ import annotations

import time as _time
from typing import ClassVar

import numpy as np

from earthcut.model.hydraulics import split_velocity
from earthcut.model.lazy import lazy_module
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory

from .assembly import QpAssembler, QpValues
from .checked_tick import CheckedTickMpc
from .config import OsqpMpcConfig  # re-exported: the plugin's settings live apart (config.py)
from .problem import ProblemBuilder, TrackingProblem
from .qp_layout import QpLayout
from .result import LocalTrajectory, MpcError, MpcNote, MpcResult, safe_stop
from .tick_inputs import TickInputs
from .warm_start import Prediction, Solution, WarmStarter, rollout

osqp = lazy_module("osqp")  # imported on first use: a mission check never loads it (model/lazy.py)

#: relative excess over a limit (flow, power, velocity) tolerated in the command of an early-stopped solve
ACCEPT_LIMIT_EXCESS = 5e-3
#: OSQP's default ``time_limit`` [s], which it takes for "no limit" (it refuses 0)
NO_TIME_LIMIT = 1e10


class OsqpMpc(CheckedTickMpc):
    """Constrained tracking MPC: flow, power, stroke and velocity limits at every step."""

    name = "osqp"
    Config = OsqpMpcConfig
    #: whether the physical limits are imposed (the ablation baseline turns them off)
    physical_constraints: ClassVar[bool] = True

    def __init__(self, machine: Machine, config: OsqpMpcConfig | None = None):
        super().__init__(machine, config)
        cfg: OsqpMpcConfig = self.config  # type: ignore[assignment]
        self.layout = QpLayout(cfg.steps)
        self.builder = ProblemBuilder(machine, cfg, constrained=self.physical_constraints)
        self.assembler = QpAssembler(self.layout)
        self.warm = WarmStarter(self.layout, self.builder.time_constant)
        self._previous: Solution | None = None
        #: the last plan: its velocities stand in for a tick's actuator velocities when none are given
        self._plan: LocalTrajectory | None = None
        #: the problem of the last tick (for inspection and the reference formulation in tests)
        self.last_problem: TrackingProblem | None = None
        self._nominal = self.assembler.values(self._nominal_problem())
        #: OSQP's wall-time limit per solve [s]: its own "none" until a real-time backend asks for a budget
        self._time_limit = NO_TIME_LIMIT
        self._new_solver()

    def _new_solver(self) -> None:
        """OSQP set up afresh on the nominal problem. Its step size adapts solve by solve (``adaptive_rho``) and
        its factorisation follows the matrices last passed, so a solver that has tracked one reference would
        start the next from where that one left it: a new reference starts from this instead, which makes
        a reference's ticks depend on it alone (a run resumed from a checkpoint goes on as the uninterrupted
        one: tests/test_resume_e2e.py)."""
        cfg: OsqpMpcConfig = self.config  # type: ignore[assignment]
        values = self._nominal
        self._solver = osqp.OSQP()
        self._solver.setup(self.layout.P.matrix(values.Px), values.q, self.layout.A.matrix(values.Ax),
                           values.l, values.u, verbose=False, warm_starting=True, polishing=cfg.polishing,
                           check_dualgap=False, eps_abs=cfg.eps_abs, eps_rel=cfg.eps_rel, max_iter=cfg.max_iter,
                           check_termination=cfg.check_termination, rho=cfg.rho,
                           adaptive_rho_interval=cfg.adaptive_rho_interval, scaling=cfg.scaling,
                           time_limit=self._time_limit)
        self._Px, self._Ax = values.Px, values.Ax

    def _nominal_problem(self) -> TrackingProblem:
        """A representative problem (mid stroke, standing still, 100 bar) to set the solver up with."""
        q = self.machine.mid_stroke()
        still = Trajectory(np.array([0.0]), q[None, :])
        return self.builder.build(self.builder.time_grid(0.0), q, np.full((4, 2), 100e5), still, 0.0)

    # ------------------------------------------------------------------ family API

    def bound_solve_time(self, realtime: bool) -> None:
        """OSQP's ``time_limit`` set to the config's ``realtime_budget_s`` on a real-time backend, none otherwise. An
        iterate stopped by it is judged like one stopped by ``max_iter`` (:meth:`_interpret`)."""
        cfg: OsqpMpcConfig = self.config  # type: ignore[assignment]
        limit = cfg.realtime_budget_s if realtime else NO_TIME_LIMIT
        if limit != self._time_limit:
            self._time_limit = limit
            self._solver.update_settings(time_limit=limit)

    def keep_out(self, zones, base) -> None:
        """Soft zone rows in the QP (:mod:`.zone_rows`); the layout and solver are rebuilt when the number of rows
        changes (a mission's first reference: its zones do not change)."""
        self.builder.keep_out(zones, base)
        if self.builder.zone_count != self.layout.zones:
            self._build_qp(self.builder.zone_count)

    def _build_qp(self, zones: int) -> None:
        """Layout, assembler, warm start and solver for ``zones`` zone rows per knot."""
        self.layout = QpLayout(self.config.steps, self.builder.zone_knots, zones)
        self.assembler = QpAssembler(self.layout)
        self.warm = WarmStarter(self.layout, self.builder.time_constant)
        self._previous = None
        self._nominal = self.assembler.values(self._nominal_problem())
        self._new_solver()

    def reset(self) -> None:
        super().reset()
        self._previous = None
        self._plan = None
        self._new_solver()

    def _tick(self, times: np.ndarray, inputs: TickInputs, reference: Trajectory, t_ref: float,
              stop_args: dict, start: float) -> MpcResult:
        q0, v0 = inputs.q0, np.clip(inputs.v0, -self.builder.velocity_max, self.builder.velocity_max)
        prediction = self.warm.predict(self._previous, times, q0, v0)
        problem = self.builder.build(times, q0, inputs.pressures, reference, t_ref,
                                     prediction.q_lin if prediction is not None else None, v0)
        return self._solve(problem, prediction, stop_args, start)

    def solve(self, problem: TrackingProblem, prediction: Prediction | None = None) -> MpcResult:
        """Solve a prepared problem (e.g. another instance's ``last_problem``), warm-started from
        ``prediction`` or, without one, from the reference rates. Keeps the solution for the next tick."""
        start = _time.perf_counter()
        stop_args = self._stop_args(problem.time, problem.q0)
        try:
            return self._solve(problem, prediction, stop_args, start)
        except Exception as exc:
            return self._fail(stop_args, start, MpcError.UNKNOWN, f"{type(exc).__name__}: {exc}")

    def _solve(self, problem: TrackingProblem, prediction: Prediction | None, stop_args: dict,
               start: float) -> MpcResult:
        self.last_problem = problem
        if prediction is None:
            prediction = self.warm.cold(problem.times, problem.q0, problem.u_ref, problem.v0)
        values = self.assembler.values(problem)
        # OSQP's update only prints on invalid data and keeps the old data: check here
        if not all(np.all(np.isfinite(v)) for v in (values.Px, values.Ax, values.q)):
            return self._fail(stop_args, start, MpcError.SOLVER_FAILED,
                              "QP data not finite (kinematics evaluated outside its range?)")
        if np.any(values.l > values.u):
            return self._fail(stop_args, start, MpcError.INFEASIBLE,
                              f"contradictory bounds on {int(np.count_nonzero(values.l > values.u))} QP rows")
        self._update(values)
        x, y = self._zone_warm_start(values, prediction)
        self._solver.warm_start(x=x, y=y)
        solved = self._solver.solve(raise_error=False)
        return self._interpret(problem, solved, stop_args, start)

    def _zone_warm_start(self, values: QpValues, prediction: Prediction) -> tuple[np.ndarray, np.ndarray]:
        """The warm start with each zone row's slack and duals made consistent with the prediction and the slack's cost.

        A row the prediction breaks starts with the slack that makes it hold and the zone row's dual at the penalty
        (the slack is used); one it keeps, with no slack and the dual the bound row needs for stationarity in the
        slack, ``penalty + a_zone y_zone + a_slack y_slack = 0``. A row that enters the problem then starts where it
        ends, instead of OSQP building a dual of the penalty's size from 0 over hundreds of iterations."""
        lay = self.layout
        z, y = prediction.z, prediction.y
        if not lay.zones:
            return z, y
        S, rows = lay.A.slots, lay.rows
        zone_coef, slack_coef = values.Ax[S["zone_slack"]], values.Ax[S["slack"]]
        cost = values.q[lay.slack]
        reached = np.einsum("kzj,kj->kz", values.Ax[S["zone_state"]], z[lay.dx[lay.knots]])
        short = np.maximum(values.l[rows.zone] - reached, 0.0)  # how far each row misses; rows left out (-inf): 0
        z, y = z.copy(), y.copy()
        z[lay.slack] = short / zone_coef
        y_zone = np.where(short > 0.0, -cost / zone_coef, np.clip(y[rows.zone], -cost / zone_coef, 0.0))
        y[rows.zone] = y_zone
        y[rows.slack] = -(cost + zone_coef * y_zone) / slack_coef
        return z, y

    def _update(self, values: QpValues) -> None:
        """Pass the new data to OSQP; matrices only when they changed (that costs a refactorisation)."""
        matrices = {}
        if not np.array_equal(values.Px, self._Px):
            matrices["Px"] = self._Px = values.Px
        if not np.array_equal(values.Ax, self._Ax):
            matrices["Ax"] = self._Ax = values.Ax
        self._solver.update(q=values.q, l=values.l, u=values.u, **matrices)

    # ------------------------------------------------------------------ results

    def _fail(self, stop_args: dict, start: float, code: MpcError, reason: str, keep: Solution | None = None,
              **info) -> MpcResult:
        """A safe stop; ``keep`` is an unfinished iterate to warm-start the next tick from (else none)."""
        self._previous = keep
        self._plan = None
        return safe_stop(**stop_args, code=code, reason=reason,
                         step_ms=(_time.perf_counter() - start) * 1e3, **info)

    def _interpret(self, problem: TrackingProblem, solved, stop_args: dict, start: float) -> MpcResult:
        status_of = osqp.SolverStatus
        info = solved.info
        status = status_of(info.status_val)
        details = dict(solver_status=str(info.status), iterations=int(info.iter),
                       solve_ms=float(info.update_time + info.solve_time) * 1e3)
        z = np.asarray(solved.x, dtype=float)
        if status in (status_of.OSQP_PRIMAL_INFEASIBLE, status_of.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            return self._fail(stop_args, start, MpcError.INFEASIBLE, f"QP infeasible ({info.status})", **details)
        if status not in (status_of.OSQP_SOLVED, status_of.OSQP_SOLVED_INACCURATE, status_of.OSQP_MAX_ITER_REACHED,
                          status_of.OSQP_TIME_LIMIT_REACHED) or not np.all(np.isfinite(z)):
            return self._fail(stop_args, start, MpcError.SOLVER_FAILED, f"solver failed ({info.status})", **details)
        _, up, um = self.layout.split(z)
        # OSQP keeps each row only to eps: a slightly negative split part would add velocity
        # that the flow row does not see, so project the split onto its bounds first
        upper = problem.velocity_max if problem.constrained else np.inf
        up, um = np.clip(up, 0.0, upper), np.clip(um, 0.0, upper)
        u = up - um
        # states from the inputs, not OSQP's state iterates: those satisfy the dynamics only to
        # eps per step, and the command must be exactly what the plan integrates to
        q = rollout(problem.q0, u, problem.step_lengths, problem.v0, problem.time_constant)
        flow_use = (up @ problem.area_extend + um @ problem.area_retract) / problem.flow_limit
        power_use = (up @ problem.power_plus + um @ problem.power_minus) / problem.power_limit
        notes = list(problem.notes)
        solution = Solution(problem.times, z.copy(), np.asarray(solved.y, dtype=float).copy())
        trajectory = LocalTrajectory(problem.times, q, u, np.vstack([problem.v0[None, :], u]),
                                     problem.time_constant)
        command = trajectory.mean_input(self.config.tick)
        if problem.constrained:  # the ramp rows keep it within the velocity limits, to eps and the grid
            command = np.clip(command, -problem.velocity_max, problem.velocity_max)
        if problem.constrained:
            command = self._guard_strokes(problem, command)
        if status != status_of.OSQP_SOLVED:
            excess = self._command_excess(problem, command)
            if excess > 0.0:
                code = MpcError.MAX_ITERATIONS if status in (status_of.OSQP_MAX_ITER_REACHED,
                                                              status_of.OSQP_TIME_LIMIT_REACHED) else MpcError.SOLVER_FAILED
                return self._fail(stop_args, start, code,
                                  f"{info.status} after {info.iter} iterations with a command that breaks the "
                                  f"limits (excess {excess:.3g}); the next tick continues from it",
                                  keep=solution, **details)
            notes.append(MpcNote.INACCURATE)
        if problem.constrained and max(flow_use.max(), power_use.max()) >= self.config.limit_margin - 1e-3:
            notes.append(MpcNote.LIMITS_ACTIVE)
        self._previous = solution
        self._plan = trajectory
        return MpcResult(ok=True, code=MpcError.NONE, reason="", trajectory=trajectory, command=command,
                         hold=self.config.tick, flow_use=flow_use, power_use=power_use, notes=tuple(notes),
                         step_ms=(_time.perf_counter() - start) * 1e3, **details)

    def _command_excess(self, problem: TrackingProblem, command) -> float:
        """How far the command of an early-stopped plan breaks a limit beyond what is tolerated (0: it does not).

        Only the command is judged — it is all that is executed before the next tick
        re-plans: its velocity, and the flow and power at the measured pressures of
        what the valves open to while it is held (through the lag tau: a straight path
        from the measured velocity to ``(1 - e) command + e v0`` at the tick's end,
        ``e = exp(-tick / tau)``; the measured start is what it is, so the end is
        judged). The strokes are kept by :meth:`_guard_strokes` whatever the solver's state.
        """
        if not problem.constrained:
            return 0.0
        opening = command
        if problem.time_constant > 0.0:
            e = float(np.exp(-self.config.tick / problem.time_constant))
            opening = (1.0 - e) * command + e * problem.v0
        plus, minus = split_velocity(opening)
        flow = float(problem.area_extend @ plus + problem.area_retract @ minus)
        power = float(problem.power_plus @ plus + problem.power_minus @ minus)
        excess = max(flow / problem.flow_max, power / problem.power_max,
                     float(np.max(np.abs(command) / problem.velocity_max))) - 1.0
        return max(0.0, excess - ACCEPT_LIMIT_EXCESS)
