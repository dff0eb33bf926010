"""Hydraulic flow, power and force of the four actuators: swing motor and three cylinders.

Shared by the MPC (its flow and power constraints are linear rows built from the
coefficients here) and the simulator (its pump saturates actuator demands with
the same formulas), so the two cannot drift apart.

Actuator order is ``(swing, boom, stick, bucket)``. Every actuator has an
*extend* side and a *retract* side: head and rod side of a cylinder; for the
swing motor, the port that turns the cabin counter-clockwise (seen from above) and
the other one. ``pressures`` arrays have shape ``(..., 4, 2)``: ``[..., i, 0]`` on
the extend side, ``[..., i, 1]`` on the retract side, in pascals.

A pump supplies the side that moves the actuator: extending draws ``a_extend * u``,
retracting ``a_retract * |u|``; the hydraulic power delivered is that flow times
the pressure on the supplied side.

A demand the limits cannot be checked on — a NaN or infinite velocity, or a NaN
pressure — is refused by :meth:`HydraulicModel.saturate`: all four actuators of that
demand go neutral (zero velocity, the safe value: a valve that closes stops the
machine; any other value is a guess) and the scale is 0; :meth:`HydraulicModel.saturation`
also says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .machine_file import MachineSpec
from .units import BAR, KW, LPM, MM

FloatArray = NDArray[np.float64]


def split_velocity(u: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """``u = u_plus - u_minus`` with both parts non-negative."""
    u = np.asarray(u, dtype=float)
    return np.maximum(u, 0.0), np.maximum(-u, 0.0)


@dataclass(frozen=True)
class HydraulicModel:
    """Areas and limits of one machine's hydraulic system, in SI units."""

    extend_area: FloatArray  # (4,) m^2 (swing: m^3/rad)
    retract_area: FloatArray  # (4,)
    pump_flow_max: float  # m^3/s, all pumps together
    power_max: float  # W of hydraulic power available (engine power x efficiency)
    engine_power: float  # W
    relief_pressure: float  # Pa
    tank_pressure: float  # Pa
    velocity_max: FloatArray  # (4,) rad/s and m/s
    reference_velocity: FloatArray  # (4,) used to allocate time along planned paths
    time_constant: float  # s, first-order lag of valve + actuator

    @staticmethod
    def from_spec(spec: MachineSpec) -> "HydraulicModel":
        head, rod = [], []
        cylinders = spec.cylinders
        for cyl in (cylinders.boom, cylinders.stick, cylinders.bucket):
            bore, rod_d = cyl.bore_mm * MM, cyl.rod_mm * MM
            head.append(cyl.count * np.pi * bore**2 / 4.0)
            rod.append(cyl.count * np.pi * (bore**2 - rod_d**2) / 4.0)
        h = spec.hydraulics
        return HydraulicModel(
            extend_area=np.array([spec.swing.displacement, *head]),
            retract_area=np.array([spec.swing.displacement, *rod]),
            pump_flow_max=h.pumps * h.pump_flow_lpm * LPM,
            power_max=h.efficiency * h.engine_power_kw * KW,
            engine_power=h.engine_power_kw * KW,
            relief_pressure=h.relief_pressure_bar * BAR,
            tank_pressure=h.tank_pressure_bar * BAR,
            velocity_max=np.array([np.radians(spec.swing.max_rate),
                                   cylinders.boom.max_speed, cylinders.stick.max_speed, cylinders.bucket.max_speed]),
            reference_velocity=np.array([np.radians(spec.swing.reference_rate), cylinders.boom.reference_speed,
                                         cylinders.stick.reference_speed, cylinders.bucket.reference_speed]),
            time_constant=h.valve_time_constant,
        )

    # ------------------------------------------------------------------ flow

    def actuator_flows(self, u: ArrayLike) -> FloatArray:
        """Pump flow each actuator draws at velocities ``u`` (..., 4) [m^3/s], non-negative."""
        plus, minus = split_velocity(u)
        return self.extend_area * plus + self.retract_area * minus

    def pump_flow(self, u: ArrayLike) -> FloatArray:
        """Total pump flow drawn [m^3/s]."""
        return self.actuator_flows(u).sum(axis=-1)

    # ------------------------------------------------------------------ power

    def supply_pressures(self, u: ArrayLike, pressures: ArrayLike) -> FloatArray:
        """Pressure on the side each actuator is supplied from, (..., 4)."""
        u = np.asarray(u, dtype=float)
        p = np.asarray(pressures, dtype=float)
        return np.where(u >= 0.0, p[..., 0], p[..., 1])

    def power(self, u: ArrayLike, pressures: ArrayLike) -> FloatArray:
        """Hydraulic power the pumps deliver [W]: sum of flow x supplied-side pressure."""
        return np.sum(self.actuator_flows(u) * self.supply_pressures(u, pressures), axis=-1)

    def power_coefficients(self, pressures: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Power = c_plus . u_plus + c_minus . u_minus for fixed pressures (linear MPC rows).

        Negative pressures (sensor noise) count as zero here, unlike in :meth:`power`.
        """
        p = np.maximum(np.asarray(pressures, dtype=float), 0.0)
        return self.extend_area * p[..., 0], self.retract_area * p[..., 1]

    # ------------------------------------------------------------------ force

    def cylinder_forces(self, pressures: ArrayLike) -> FloatArray:
        """Net force of each cylinder pushing out [N] (and the swing torque [N m]), (..., 4)."""
        p = np.asarray(pressures, dtype=float)
        return p[..., 0] * self.extend_area - p[..., 1] * self.retract_area

    def force_limits(self) -> tuple[FloatArray, FloatArray]:
        """Largest pull and push each actuator can exert at relief pressure."""
        return -self.relief_pressure * self.retract_area, self.relief_pressure * self.extend_area

    # ------------------------------------------------------------------ saturation

    def saturate(self, u: ArrayLike, pressures: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Scale velocity demands down uniformly so that velocity, flow and power limits hold.

        This is what a load-sensing pump with power control does when the operator asks
        for more than it can give: every function slows in proportion. Returns the
        achievable velocities and the scale factor applied (1 = no saturation). A demand
        with a non-finite velocity or pressure is refused: zero velocities and scale 0
        (see :meth:`saturation` for the reason).
        """
        result = self.saturation(u, pressures)
        return result.velocity, result.scale

    def saturation(self, u: ArrayLike, pressures: ArrayLike) -> "Saturation":
        """:meth:`saturate` with the demands it refused and why."""
        u = np.asarray(u, dtype=float)
        p = np.asarray(pressures, dtype=float)
        bad_u = ~np.all(np.isfinite(u), axis=-1)
        bad_p = np.broadcast_to(~np.all(np.isfinite(p), axis=(-2, -1)), bad_u.shape)
        refused = bad_u | bad_p
        if refused.any():  # neutral for those rows; the rest are saturated as usual
            u = np.where(refused[..., None], 0.0, u)
            p = np.where(refused[..., None, None], 0.0, p)
        # np.where evaluates both branches: a zero or denormal demand divides to inf there, and is not taken
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            per_axis = np.where(np.abs(u) > self.velocity_max, self.velocity_max / np.abs(u), 1.0)
            scale = per_axis.min(axis=-1)
            flow = self.pump_flow(u * scale[..., None])
            scale = np.where(flow > self.pump_flow_max, scale * self.pump_flow_max / flow, scale)
            power = self.power(u * scale[..., None], p)
            scale = np.where(power > self.power_max, scale * self.power_max / power, scale)
        scale = np.where(refused, 0.0, scale)
        reasons = []
        if bad_u.any():
            reasons.append("non-finite velocity demand")
        if (bad_p & ~bad_u).any():
            reasons.append("non-finite pressures (the power limit cannot be checked)")
        reason = f"{' and '.join(reasons)}: neutral" if reasons else ""
        return Saturation(u * scale[..., None], scale, refused, reason)


@dataclass(frozen=True)
class Saturation:
    """What the pump makes of velocity demands: the achievable velocities, the scale and what it refused."""

    velocity: FloatArray  # (..., 4) achievable velocities (zero where refused)
    scale: FloatArray  # (...) factor applied to each demand (1: none, 0: refused)
    refused: NDArray[np.bool_]  # (...) demands with a non-finite velocity or pressure, sent neutral
    reason: str  # why any was refused ("" when none was)
