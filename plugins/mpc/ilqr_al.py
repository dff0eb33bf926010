"""The paper's MPC solver (section VI-B): constrained iLQR with an augmented Lagrangian.

Same problem as the ``osqp`` plugin — the :class:`~.problem.ProblemBuilder`'s model
(valve lag, swing acceleration), cost (tip or configuration space), limits (flow,
power as the sum of pressure x flow at the measured pressures, strokes with their
recovery paths, velocities, ramps) and step grid — solved differently: iLQR on the
exact nonlinear output (the tip's kinematics re-evaluated at every iterate instead of
linearised once along a predicted trajectory), controls that are the valve references
with their ramp limits as bounds (control-limited DDP, :mod:`.ilqr.backward`), and the
flow, power, stroke and velocity limits in an augmented Lagrangian whose multipliers and
penalties are updated in an outer loop, warm-started from the previous tick's controls
and multipliers (:mod:`.ilqr.solver`).

The site's zones (:meth:`IlqrAlMpc.keep_out`) are the rows ``osqp`` takes (:mod:`.zone_rows`),
linearised each tick along the rollout of the solve's start (the previous plan's controls
shifted onto the tick, from the measured state: ``osqp``'s predicted trajectory), and kept as
augmented-Lagrangian rows on the states at the zone knots; their penalty stands in for the QP's
slack. Without zones the tick is the one before, operation for operation.

The command is built as ``osqp`` builds it (the valve reference that lands on the
plan's velocity at the tick's end), kept within the velocity limits and, through a
last guard, within the strokes. The AL keeps its rows only to its tolerance, and a tick
may end unfinished (a bounded number of iterations), so the valve opening the command
leads to is scaled onto the flow and power limits where it is over them. A tick never
raises: bad input, a non-finite or failed solve give a safe stop with a reason code
(:class:`~.result.MpcError`).
"""

from __future__ import annotations

import dataclasses
import time as _time

import numpy as np

from earthcut.model.frames import BasePose
from earthcut.model.hydraulics import split_velocity
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory
from earthcut.model.zones import SiteZones

from .checked_tick import CheckedTickMpc
from .ilqr.config import IlqrAlConfig
from .ilqr.solver import AlIlqr, Iterate, Outcome, SolveFailed, shift
from .problem import ProblemBuilder, TrackingProblem
from .result import LocalTrajectory, MpcError, MpcNote, MpcResult, safe_stop
from .tick_inputs import TickInputs
from .zone_rows import ZoneRows


class IlqrAlMpc(CheckedTickMpc):
    """Constrained tracking MPC by iLQR with an augmented Lagrangian (the paper's method)."""

    name = "ilqr_al"
    Config = IlqrAlConfig

    def __init__(self, machine: Machine, config: IlqrAlConfig | None = None):
        super().__init__(machine, config)
        cfg: IlqrAlConfig = self.config  # type: ignore[assignment]
        self.builder = ProblemBuilder(machine, cfg, constrained=True)
        self.solver = AlIlqr(cfg, self.builder.outputs, machine.length_min, machine.length_max)
        self._previous: Iterate | None = None
        self._plan: LocalTrajectory | None = None
        #: the problem of the last tick (inspection, tests)
        self.last_problem: TrackingProblem | None = None
        #: the site's zone rows (:meth:`keep_out`; None: none)
        self.zone_rows: ZoneRows | None = None

    # ------------------------------------------------------------------ family API

    def reset(self) -> None:
        super().reset()
        self._previous = None
        self._plan = None
        self.solver.damping = self.config.damping_initial

    def keep_out(self, zones: SiteZones | None, base: BasePose | None) -> None:
        """The zone rows ``osqp`` takes (:mod:`.zone_rows`), as augmented-Lagrangian rows linearised each tick along
        the solve's start (module docstring); None or empty: none. The builder is not told: it would linearise them
        along the reference."""
        cfg = self.config
        self.zone_rows = (None if zones is None or zones.empty
                          else ZoneRows(self.machine, zones, base, cfg.zone_buffer, cfg.zone_activation))

    def _tick(self, times: np.ndarray, inputs: TickInputs, reference: Trajectory, t_ref: float,
              stop_args: dict, start: float) -> MpcResult:
        problem = self.builder.build(times, inputs.q0, inputs.pressures, reference, t_ref, None, inputs.v0)
        previous = shift(self._previous, times)
        if self.zone_rows is not None:
            previous = self.solver.start(problem, previous)
            problem = self._with_zones(problem, previous)
        return self._solve(problem, previous, stop_args, start)

    def _with_zones(self, problem: TrackingProblem, start: Iterate) -> TrackingProblem:
        """``problem`` with the zone rows linearised along the rollout of ``start``'s controls (``ZONES_NEAR`` noted
        where a row is active), as ``osqp`` linearises them along its prediction."""
        assert self.zone_rows is not None
        rows = self.zone_rows.linearise(self.solver.rollout(problem, start.w), self.builder.zone_knots)
        notes = problem.notes + ((MpcNote.ZONES_NEAR,) if rows.active else ())
        return dataclasses.replace(problem, zones=rows, zone_penalty=self.config.zone_penalty, notes=notes)

    def solve(self, problem: TrackingProblem, start: Iterate | None = None) -> MpcResult:
        """Solve a prepared problem, from ``start`` or cold; keeps the solution for the next tick."""
        begin = _time.perf_counter()
        stop_args = self._stop_args(problem.time, problem.q0)
        try:
            return self._solve(problem, start, stop_args, begin)
        except Exception as exc:
            return self._fail(stop_args, begin, MpcError.UNKNOWN, f"{type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ solve and result

    def _solve(self, problem: TrackingProblem, start: Iterate | None, stop_args: dict, begin: float) -> MpcResult:
        self.last_problem = problem
        solve_start = _time.perf_counter()
        try:
            outcome = self.solver.solve(problem, start)
        except (SolveFailed, np.linalg.LinAlgError, FloatingPointError) as exc:
            return self._fail(stop_args, begin, MpcError.SOLVER_FAILED, f"solve failed: {exc}",
                              solver_status="failed")
        solve_ms = (_time.perf_counter() - solve_start) * 1e3
        details = dict(solver_status="converged" if outcome.converged else "unfinished",
                       iterations=outcome.iterations, solve_ms=solve_ms)
        if not (np.all(np.isfinite(outcome.u)) and np.all(np.isfinite(outcome.q))):
            return self._fail(stop_args, begin, MpcError.SOLVER_FAILED, "solve diverged (non-finite plan)", **details)
        return self._result(problem, outcome, stop_args, begin, details)

    def _result(self, problem: TrackingProblem, outcome: Outcome, stop_args: dict, begin: float,
                details: dict) -> MpcResult:
        cfg = self.config
        u = outcome.u
        plus, minus = split_velocity(u)
        flow_use = (plus @ problem.area_extend + minus @ problem.area_retract) / problem.flow_limit
        power_use = (plus @ problem.power_plus + minus @ problem.power_minus) / problem.power_limit
        trajectory = LocalTrajectory(problem.times, outcome.q, u, np.vstack([problem.v0[None, :], u]),
                                     problem.time_constant)
        command = np.clip(trajectory.mean_input(cfg.tick), -problem.velocity_max, problem.velocity_max)
        command, _ = self._limit_command(problem, command)
        command = self._guard_strokes(problem, command)
        notes = list(problem.notes)
        if not outcome.converged:
            # an unfinished solve is still a plan the model can execute (ramps kept exactly by the
            # bounded controls, states the rollout of its velocities) and its command has just been
            # scaled onto the flow and power limits: it is used, and the next tick continues from it
            notes.append(MpcNote.INACCURATE)
        if max(flow_use.max(), power_use.max()) >= cfg.limit_margin - 1e-3:
            notes.append(MpcNote.LIMITS_ACTIVE)
        self._previous = outcome.iterate
        self._plan = trajectory
        return MpcResult(ok=True, code=MpcError.NONE, reason="", trajectory=trajectory, command=command,
                         hold=cfg.tick, flow_use=flow_use, power_use=power_use, notes=tuple(notes),
                         step_ms=(_time.perf_counter() - begin) * 1e3, **details)

    def _fail(self, stop_args: dict, begin: float, code: MpcError, reason: str, **info) -> MpcResult:
        """A safe stop; the next tick starts cold."""
        self._previous = None
        self._plan = None
        return safe_stop(**stop_args, code=code, reason=reason, step_ms=(_time.perf_counter() - begin) * 1e3,
                         **info)

    def _limit_command(self, problem: TrackingProblem, command: np.ndarray) -> tuple[np.ndarray, float]:
        """The command whose valve opening at the tick's end keeps the flow and power limits, and by how
        much the plan's was over them (relative; 0 if not).

        Through the lag the opening moves on a straight line from the measured velocity
        ``v0`` to ``(1 - e) command + e v0`` (``e = exp(-tick / tau)``); flow and power
        are convex, so keeping both ends within the limits keeps the whole tick
        within them. Where the end is over, it is scaled down onto the limits (what the
        pump would do, here before the valves open) and the command re-derived.
        """
        tick = self.config.tick
        e = float(np.exp(-tick / problem.time_constant)) if problem.time_constant > 0.0 else 0.0
        opening = (1.0 - e) * command + e * problem.v0
        plus, minus = split_velocity(opening)
        ratio = max(float(problem.area_extend @ plus + problem.area_retract @ minus) / problem.flow_max,
                    float(problem.power_plus @ plus + problem.power_minus @ minus) / problem.power_max)
        if ratio <= 1.0:
            return command, 0.0
        limited = (opening / ratio - e * problem.v0) / (1.0 - e)
        return np.clip(limited, -problem.velocity_max, problem.velocity_max), ratio - 1.0

