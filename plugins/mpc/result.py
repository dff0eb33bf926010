"""What one MPC tick returns: the local trajectory, the command to send, and how the solve went.

Failures never raise out of :meth:`~earthcut.plugins.mpc.base.MpcPlugin.step`: they
come back as a result with ``ok == False``, a *safe stop* command (zero velocities)
and a numeric :class:`MpcError` code with a reason text, in the style of Nav2's
controller error codes, so a behaviour can branch on the code and log the text.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.messages import ActuatorCommand
from earthcut.model.trajectory import interpolate

FloatArray = NDArray[np.float64]


class MpcError(enum.IntEnum):
    """Why a tick produced no usable motion (``NONE`` when it did). Values are stable for reports."""

    NONE = 0
    UNKNOWN = 600  #: an unexpected exception inside the tick
    INVALID_STATE = 601  #: measured configuration or pressures missing, wrong shape or not finite
    INVALID_REFERENCE = 602  #: reference trajectory or its time not usable (NaN, empty)
    INFEASIBLE = 603  #: the solver proved the QP infeasible (should not happen: constraints are relaxed)
    MAX_ITERATIONS = 604  #: the solver ran out of iterations or of its real-time budget with a solution that
    #: breaks the limits
    SOLVER_FAILED = 605  #: the solver reported a numerical failure or a non-finite solution


class MpcNote(enum.IntEnum):
    """Non-fatal conditions worth telling a behaviour about (the motion is still valid)."""

    START_OUTSIDE_STROKE = 1  #: the measured state is outside a stroke; the plan moves back in
    REFERENCE_OUTSIDE_STROKE = 2  #: the reference leaves a stroke; it is tracked clipped to the stroke
    LIMITS_ACTIVE = 3  #: flow or power is at its limit somewhere in the plan: the reference is slowed
    INACCURATE = 4  #: the solver stopped early but its solution keeps the limits
    ZONES_NEAR = 5  #: a site zone is within the rows' activation distance of the plan: its rows keep the plan out


@dataclass(frozen=True)
class LocalTrajectory:
    """The planned motion: states at ``times``, velocities over ``[times[k], times[k+1])``.

    With the valve-lag model (:mod:`.problem`, ``time_constant`` tau > 0) ``u[k]`` is
    the velocity the actuator reaches at the end of step ``k`` (``rate``: the same at
    the step times, the measured one first); with the integrator model (tau = 0) the
    velocity held over the step.
    """

    times: FloatArray  # (N+1,) machine time [s]
    q: FloatArray  # (N+1, 4) swing and cylinder lengths
    u: FloatArray  # (N, 4) swing rate and cylinder velocities
    rate: FloatArray | None = None  # (N+1, 4) velocities at the step times (the start's, then u)
    time_constant: float = 0.0  # s, the valve lag the plan was made with

    def sample(self, time: ArrayLike) -> FloatArray:
        """Planned configurations at machine times (held at the ends)."""
        return interpolate(self.times, self.q, time)

    def velocity_at(self, time: float) -> FloatArray:
        """Planned actuator velocities at machine ``time`` (held at the ends)."""
        rate = self.rate if self.rate is not None else np.vstack([self.u[:1], self.u])
        return interpolate(self.times, rate, time)

    def mean_input(self, duration: float) -> FloatArray:
        """The velocity reference to hold for the first ``duration`` seconds.

        Integrator model: the mean planned velocity, which lands on the planned state
        and keeps every limit the plan keeps (flow, power and velocity are convex, the
        pressures constant over the horizon). Valve lag tau: the reference whose lag
        lands on the planned velocity at the end, ``(v(T) - e v(0)) / (1 - e)``, ``e =
        exp(-T / tau)``; on the way the valve opening moves straight from ``v(0)`` to
        ``v(T)``, so the flow and power the opened valves demand stay within the
        plan's limits (the plan's per-step references, held one tick, would not).
        """
        start = self.times[0]
        duration = min(float(duration), float(self.times[-1] - start))
        if self.time_constant <= 0.0 or self.rate is None:
            overlap = np.clip(np.minimum(self.times[1:], start + duration) - self.times[:-1], 0.0, None)
            return overlap @ self.u / duration
        e = np.exp(-duration / self.time_constant)
        return (self.velocity_at(start + duration) - e * self.rate[0]) / (1.0 - e)

    @staticmethod
    def hold(time: float, q: FloatArray, dt: float, steps: int) -> "LocalTrajectory":
        """Standing still at ``q`` (what a safe stop plans)."""
        times = time + dt * np.arange(steps + 1)
        return LocalTrajectory(times, np.tile(q, (steps + 1, 1)), np.zeros((steps, 4)), np.zeros((steps + 1, 4)))


@dataclass(frozen=True)
class MpcResult:
    """Outcome of one MPC tick."""

    ok: bool
    code: MpcError
    reason: str
    trajectory: LocalTrajectory
    command: FloatArray  # (4,) velocities to hold for `hold` s: the plan's mean over that time (zeros on failure)
    hold: float  # s the command stays valid; the backend goes neutral after it
    solver_status: str = ""
    iterations: int = 0
    solve_ms: float = 0.0  # solver's own update + solve time
    step_ms: float = 0.0  # whole tick, linearisation and bookkeeping included
    flow_use: FloatArray = field(default_factory=lambda: np.zeros(0))  # (N,) planned flow / limit
    power_use: FloatArray = field(default_factory=lambda: np.zeros(0))  # (N,) planned power / limit
    notes: tuple[MpcNote, ...] = ()

    @property
    def flow_margin(self) -> float:
        """1 - largest planned flow as a fraction of the pump limit (negative: over the limit)."""
        return 1.0 - float(self.flow_use.max()) if self.flow_use.size else 1.0

    @property
    def power_margin(self) -> float:
        """1 - largest planned power as a fraction of the engine's limit (negative: over the limit)."""
        return 1.0 - float(self.power_use.max()) if self.power_use.size else 1.0

    def actuator_command(self) -> ActuatorCommand:
        """The command as the backend message (velocities valid for ``hold`` seconds)."""
        return ActuatorCommand(time=float(self.trajectory.times[0]), velocities=self.command.copy(),
                               hold=self.hold)


def safe_stop(time: float, q: FloatArray, dt: float, steps: int, hold: float, code: MpcError,
              reason: str, **info) -> MpcResult:
    """A failed tick: zero velocities and a trajectory that stands still at ``q``."""
    q = np.where(np.isfinite(q), q, 0.0) if np.shape(q) == (4,) else np.zeros(4)
    return MpcResult(ok=False, code=code, reason=reason, trajectory=LocalTrajectory.hold(time, q, dt, steps),
                     command=np.zeros(4), hold=hold, **info)
