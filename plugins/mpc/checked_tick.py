"""``CheckedTickMpc``: the tick every constrained MPC plugin runs — check, build the grid, solve, never raise.

``osqp``, ``ilqr_al`` and ``cvxpy`` differ in how they solve a tick, not in what comes before
and around it: the measured state and the reference are checked (:func:`.tick_inputs.check_tick`),
unusable input and any exception become a safe stop with a reason code (the executive must be
able to stop the machine whatever the MPC got), and the step grid starts at the tick's time.
A plugin implements :meth:`_tick` (the solve) and :meth:`_fail` (its safe stop, dropping what it
keeps between ticks); :meth:`_guard_strokes` keeps the command it holds over the tick inside the strokes.
"""

from __future__ import annotations

import abc
import time as _time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from earthcut.model.trajectory import Trajectory

from .base import MpcPlugin
from .result import MpcError, MpcResult
from .spool_state import SpoolState
from .tick_inputs import TickInputs, Unusable, check_tick


class CheckedTickMpc(MpcPlugin, abc.ABC):
    """An MPC plugin whose :meth:`step` checks its inputs and turns every failure into a safe stop."""

    _plan: Any  # the last tick's plan (a LocalTrajectory), the start velocity when none is measured
    builder: Any  # the plugin's ProblemBuilder (its time grid)

    def step(self, time: float, q_measured: ArrayLike, pressures: ArrayLike, reference: Trajectory,
             t_ref: float, q_rate: ArrayLike | None = None) -> MpcResult:
        start = _time.perf_counter()
        q0 = np.asarray(q_measured, dtype=float)
        stop_args = self._stop_args(float(time) if np.isfinite(time) else 0.0, q0)
        try:
            checked = check_tick(time, q0, pressures, reference, t_ref, q_rate, self._plan)
            if isinstance(checked, Unusable):
                result = self._fail(stop_args, start, checked.code, checked.reason)
            else:
                checked = self._from_spools(float(time), checked)
                times = self.builder.time_grid(float(time))
                result = self._tick(times, checked, reference, float(t_ref), stop_args, start)
                if result.ok:
                    self.spools.sent(float(time), np.clip(checked.v0, -self.builder.velocity_max,
                                                          self.builder.velocity_max), result.command, result.hold)
                    return result
        except Exception as exc:  # a tick must never take the executive down
            result = self._fail(stop_args, start, MpcError.UNKNOWN, f"{type(exc).__name__}: {exc}")
        self.spools.clear()  # a safe stop: the backend goes neutral its own way; measure again after it
        return result

    def reset(self) -> None:
        """Forget what the valves were sent: before a new reference the executive may have moved them otherwise."""
        self.spools.clear()

    @property
    def spools(self) -> SpoolState:
        """The valves' spool states implied by the commands this plugin sent (:mod:`.spool_state`)."""
        spools = self.__dict__.get("_spools")
        if spools is None:
            spools = self.__dict__["_spools"] = SpoolState(self.builder.time_constant)
        return spools

    def _from_spools(self, time: float, inputs: TickInputs) -> TickInputs:
        """``inputs`` with the start velocities the spool states the commands sent imply, where known: the flow the
        pump delivers, also for a cylinder stalled at relief or a swing accelerating at relief."""
        spools = self.spools.at(time)
        if spools is None:
            return inputs
        return TickInputs(inputs.q0, inputs.pressures, spools)

    def _stop_args(self, time: float, q: np.ndarray) -> dict[str, Any]:
        """What a safe stop at ``time`` from configuration ``q`` needs besides its reason (:func:`.result.safe_stop`)."""
        cfg = self.config
        return dict(time=time, q=q, dt=cfg.dt, steps=cfg.steps, hold=cfg.tick)

    def _guard_strokes(self, problem: Any, command: np.ndarray) -> np.ndarray:
        """Slow a cylinder whose held command would take its rest point ``q + tau v + tick u`` across a stroke end.

        Through the valve lag tau, a cylinder at velocity ``v`` held at ``u`` for the tick ``T`` and then
        stopped comes to rest at ``q + tau v + T u``, never beyond it on the way. The solvers keep the
        stroke rows only to their tolerance (a few tenths of a millimetre), and the command held over the tick is
        not the plan's per-step inputs: this keeps that rest point, hence the executed motion, inside. A
        cylinder that would already coast outside is not sped farther out. Slowing one actuator only
        lowers flow and power.
        """
        hold = self.config.tick
        coast = problem.q0[1:] + problem.time_constant * problem.v0[1:]
        lo = np.minimum(self.machine.length_min, coast)
        hi = np.maximum(self.machine.length_max, coast)
        end = np.clip(coast + hold * command[1:], lo, hi)
        guarded = command.copy()
        guarded[1:] = (end - coast) / hold
        return guarded

    @abc.abstractmethod
    def _tick(self, times: np.ndarray, inputs: TickInputs, reference: Trajectory, t_ref: float,
              stop_args: dict, start: float) -> MpcResult:
        """Solve the tick on its step grid ``times`` from the checked ``inputs``."""

    @abc.abstractmethod
    def _fail(self, stop_args: dict, start: float, code: MpcError, reason: str, **info: Any) -> MpcResult:
        """A safe stop with ``code`` and ``reason``."""
