"""Time allocation: a geometric path becomes a time-stamped reference for the MPC (paper VI-B).

Each segment gets the shortest traversal time that keeps every actuator within its
reference velocity, ``dt_v = max_i |dq_i| / v_ref_i`` — and, given the phase's
:class:`PumpLimits`, the pumps and the engine within reach too: moving several
actuators together at their reference speeds asks for more oil than the pumps give
(1.4x in a cut). Flow and power are linear in the velocity for a fixed direction of
motion and fixed pressures, so the segment's flow and power limits are times as well:

* ``dt_q = pump_flow(dq) / (margin * pump_flow_max)``;
* ``dt_p = power(dq, p_nominal) / (margin * power_max)`` at the phase's nominal supply
  pressure (the MPC meets the measured one; this keeps the reference near what it can track).

``dt = max(dt_v, dt_q, dt_p)``. Between knots the reference is linear in configuration
space, so its velocity is constant per segment and one of the three limits is met exactly.

A phase starts and ends at rest, and the machine cannot jump to full speed: the swing's
acceleration is limited (30 deg/s^2 on a 30-t machine, a second to reach full swing
speed) and the valves lag. :func:`with_ramps` therefore warps the allocated time so the
path speed rises linearly from rest over ``T_r`` at the start and falls back to rest over
``T_r`` at the end (a trapezoidal speed profile along the path; a triangle for a path too
short to reach full speed), ``T_r`` being the time the slowest actuator needs to reach its
peak velocity of the phase. Without it the true tip lags up to a metre behind a swinging
reference mid-phase.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.hydraulics import HydraulicModel
from earthcut.model.trajectory import Trajectory

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PumpLimits:
    """What one phase may draw: ``margin`` of the pumps' flow and of the hydraulic power at ``pressure``."""

    hydraulics: HydraulicModel
    pressure: float  #: nominal supply pressure of the phase [Pa]
    margin: float = 0.9  #: fraction of the pump flow and of the hydraulic power the reference may use

    def segment_times(self, dq: FloatArray) -> FloatArray:
        """Shortest times ``(K,)`` of segments ``dq`` ``(K, 4)`` within the flow and power limits."""
        h = self.hydraulics
        flow = h.pump_flow(dq)  # oil volume of each segment [m^3]
        energy = h.power(dq, np.full(dq.shape + (2,), self.pressure))  # [J] at the nominal pressure
        return np.maximum(flow / (self.margin * h.pump_flow_max), energy / (self.margin * h.power_max))


def allocate(q: ArrayLike, reference_velocity: ArrayLike, label: str = "", min_dt: float = 1e-3,
             pump: PumpLimits | None = None) -> Trajectory:
    """Trajectory through knots ``q`` (K, 4) at the reference velocities (zero-length segments dropped),
    slowed where a segment would exceed ``pump``'s flow or power."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    v_ref = np.asarray(reference_velocity, dtype=float)
    if len(q) > 1:
        keep = np.concatenate([[True], np.any(np.abs(np.diff(q, axis=0)) > 1e-12, axis=1)])
        q = q[keep]
    if len(q) == 1:  # a phase with nothing to do still hands the MPC a (held) reference
        q = np.concatenate([q, q])
        return Trajectory(np.array([0.0, min_dt]), q, label)
    dq = np.diff(q, axis=0)
    dt = np.max(np.abs(dq) / v_ref, axis=1)
    if pump is not None:
        dt = np.maximum(dt, pump.segment_times(dq))
    dt = np.maximum(dt, min_dt)
    return Trajectory(np.concatenate([[0.0], np.cumsum(dt)]), q, label)


def acceleration_limits(swing_acceleration: float, velocity_max: ArrayLike, time_constant: float) -> FloatArray:
    """Largest change of rate per second of each actuator (4,): the swing's limit; a cylinder reaches
    full speed in about three of its valve's time constants."""
    velocity_max = np.asarray(velocity_max, dtype=float)
    return np.concatenate([[swing_acceleration], velocity_max[1:] / (3.0 * time_constant)])


#: knots added in each ramp (evenly spaced in time) so the piecewise-linear reference follows the ramp
RAMP_KNOTS = 8


def ramp_time(trajectory: Trajectory, acceleration: ArrayLike) -> float:
    """Time ``T_r`` [s] for the slowest actuator to reach its peak velocity of ``trajectory`` at ``acceleration``."""
    if len(trajectory.t) < 2:
        return 0.0
    velocity = np.abs(np.diff(trajectory.q, axis=0)) / np.diff(trajectory.t)[:, None]
    return float(np.max(velocity.max(axis=0) / np.asarray(acceleration, dtype=float)))


def with_ramps(trajectory: Trajectory, acceleration: ArrayLike, add_knots: bool = True) -> Trajectory:
    """``trajectory`` retimed with a linear speed ramp from and to rest (see the module docstring).

    The path is unchanged; nominal time ``s`` (the allocation's) maps to real time ``t(s)``:
    ``sqrt(2 T_r s)`` over the first ``T_r / 2`` of ``s``, ``s + T_r / 2`` in the middle and the
    mirror image at the end, so the duration grows by ``T_r`` (for ``S >= T_r``; a shorter path
    takes ``2 sqrt(S T_r)``). Speed never exceeds the allocation's, so no limit it kept is lost.
    With ``add_knots`` knots are added inside the ramps (needed where the path has long
    segments); without, only the existing knots are retimed, so knot indices keep their
    meaning (the cut's grading slice) — enough where the knots are dense.
    """
    ramp = ramp_time(trajectory, acceleration)
    total = trajectory.duration
    if ramp <= 0.0 or total <= 0.0:
        return trajectory
    half = min(0.5 * ramp, 0.5 * total)  # nominal time spent in each ramp
    u = (np.arange(1, RAMP_KNOTS + 1) / RAMP_KNOTS) ** 2  # evenly spaced in real time, to the ramp's end
    extra = np.concatenate([half * u, total - half * u]) if add_knots else np.zeros(0)
    s = np.unique(np.concatenate([trajectory.t, extra]))
    q = trajectory.sample(s)
    t = np.where(s <= half, np.sqrt(2.0 * ramp * s), s + 0.5 * ramp)
    end = (total + ramp) if total >= ramp else 2.0 * np.sqrt(total * ramp)
    t = np.where(s >= total - half, end - np.sqrt(2.0 * ramp * np.maximum(total - s, 0.0)), t)
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    return Trajectory(t[keep], q[keep], trajectory.label)
