"""Valves, pump and cylinder end stops: what the low-level controller can make the actuators do.

Each control step (100 Hz) the velocity references go through, in the order oil does:

1. **End stops** — a reference that would drive a cylinder further into its end stop
   is cut, and within ``CUSHION`` of the stop the speed is ramped down (end cushions).
   The same limit is applied again to what the pump delivers (below), since the
   lagged spool may still hold a demand from before the stop was reached.
2. **Valve** — pilot pressures move each spool (deadband, hysteresis, metering curve and
   the first-order lag of the machine file's ``valve_time_constant``; :mod:`.valves`).
   Velocity references (:meth:`ActuatorModel.step`) are first scaled down together to the
   rated speeds and turned into pilot pressures by the valves' nominal inverse; pilot
   pressures from a valve controller (:meth:`ActuatorModel.step_pilot`, the CAN emulator)
   go to the spools as they are.
3. **Pump** — :meth:`HydraulicModel.saturate` scales all demands down together when
   they exceed the velocity limits, the pump flow or the engine's hydraulic power at
   the current pressures (a load-sensing pump with power control).
4. **Swing inertia** — the swing rate changes by at most the file's
   ``max_acceleration`` (given in deg/s^2 in the file, used in rad/s^2).

Relief is not here: the joints are driven in PyBullet by velocity motors whose force
limit is the relief pressure on the loaded side (:meth:`ActuatorModel.joint_force_limits`),
so a cylinder whose load exceeds relief stalls — or yields — by itself.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from earthcut.model.machine import Machine

from .valves import ValveBank, ValveParameters

FloatArray = NDArray[np.float64]

#: length over which a cylinder's speed ramps down into its end stop [m]
CUSHION = 0.01
#: slowest speed a cushion lets a cylinder creep into its stop, as a share of max speed
CUSHION_FLOOR = 0.05


class ActuatorModel:
    """Valve lag, end stops, pump saturation and swing acceleration of one machine."""

    def __init__(self, machine: Machine, dt: float, valves: ValveParameters | None = None):
        self.hyd = machine.hydraulics
        self.length_min = machine.length_min
        self.length_max = machine.length_max
        self.dt = dt
        # the machine file gives it in deg/s^2 (like every angle there); the joint rates are rad/s
        self.swing_accel = math.radians(machine.spec.swing.max_acceleration)  # rad/s^2
        hyd = self.hyd
        p, pt = hyd.relief_pressure, hyd.tank_pressure
        self._push = p * hyd.extend_area - pt * hyd.retract_area  # loaded side at relief, other at tank
        self._pull = p * hyd.retract_area - pt * hyd.extend_area
        self.valves = ValveBank(hyd.velocity_max, dt, hyd.time_constant, valves or ValveParameters())
        self.output = np.zeros(4)  # what the actuators are driven at
        self.scale = 1.0  # last saturation factor (1: none)

    @property
    def spool(self) -> FloatArray:
        """The valves' present opening, as a velocity demand [rad/s, m/s]."""
        return self.valves.demand

    def reset(self) -> None:
        self.valves.reset()
        self.output[:] = 0.0
        self.scale = 1.0

    def end_stop_limit(self, q: FloatArray, u: FloatArray) -> FloatArray:
        """``u`` with motion into an end stop removed and cushioned near it."""
        u = np.array(u, dtype=float)
        lengths = q[1:]
        vmax = self.hyd.velocity_max[1:]
        to_max = self.length_max - lengths
        to_min = lengths - self.length_min
        ramp_out = vmax * np.minimum(np.maximum(to_max * (1.0 / CUSHION), CUSHION_FLOOR), 1.0)
        ramp_in = vmax * np.minimum(np.maximum(to_min * (1.0 / CUSHION), CUSHION_FLOOR), 1.0)
        ramp_out[to_max <= 0.0] = 0.0
        ramp_in[to_min <= 0.0] = 0.0
        u[1:] = np.minimum(np.maximum(u[1:], -ramp_in), ramp_out)
        return u

    def step(self, command: FloatArray, q: FloatArray, pressures: FloatArray) -> FloatArray:
        """Actuator velocities for this step from velocity references and the current pressures."""
        return self.step_pilot(self.pilot_for_command(command, q), q, pressures)

    def pilot_for_command(self, command: FloatArray, q: FloatArray) -> FloatArray:
        """The pilot pressures ``(4, 2)`` [bar] the sim's valve driver sets for velocity references ``command``:
        end stops, then all functions slowed alike to the rated speeds, then the valves' nominal inverse.
        ``step`` is ``step_pilot`` of these; apart, a fault between the two can change what reaches the spools."""
        target = self.end_stop_limit(q, command)
        vmax = self.hyd.velocity_max
        over = float(np.max(np.abs(target) / vmax))
        if over > 1.0:  # all functions slowed alike, as the pump would
            target = target / over
        return self.valves.pilot_for(target)

    def step_pilot(self, pilot: FloatArray, q: FloatArray, pressures: FloatArray) -> FloatArray:
        """Actuator velocities for this step from pilot pressures ``(4, 2)`` [bar] and the current pressures."""
        demand = self.valves.step(pilot)
        u, scale = self.hyd.saturate(demand, pressures)
        self.scale = float(scale)
        u = self.end_stop_limit(q, u)
        limit = self.swing_accel * self.dt
        u[0] = self.output[0] + min(max(float(u[0] - self.output[0]), -limit), limit)
        self.output = u
        return u

    def joint_force_limits(self, force_sign: FloatArray) -> FloatArray:
        """Largest force (cylinders, N) and torque (swing, N m) each actuator can hold.

        ``force_sign`` says which side is loaded (+: pushing, head/extend side). The
        other side sits at tank pressure.
        """
        return np.where(force_sign >= 0.0, self._push, self._pull)
