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
