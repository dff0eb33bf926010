"""Test support: the machine model as a closed-loop plant for the MPC's tests, bench and plots.

Not a simulator (that is the ``sim`` backend's job). The plant is the kinematic model
with the actuator chain of the simulator's low-level controller
(``backends/sim/hydraulics_sim.py``), every 10 ms sub-step: the valve follows the
command with its first-order lag (``machine.hydraulics.time_constant``), the pump
saturates what the valves ask (``saturate(spool, p)``), the swing's rate changes by at
most the machine file's ``swing.max_acceleration``, and ``q`` integrates the result.
Each tick it holds the controller's command for the tick (as a backend holds an
``ActuatorCommand``), with cylinder pressures ``p`` from a :class:`LoadProfile`
(a prescribed function of time, e.g. high pressures while digging). No end stops:
states may leave the strokes, so that a test can see whether the controller lets them.

It records, every sub-step, what the controller's commands ask of the pumps at the
plant's pressures — flow and power of the opened valves (the lagged commands: the
pump sees the spools, not the command, which may lead them) before saturation, as
fractions of their limits. That is the quantity of the paper's Fig. 10c: the MPC
should keep it at or below 1, an unconstrained tracker goes over (and the pump then
slows every function).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory

from .base import MpcPlugin

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LoadProfile:
    """Cylinder pressures ``(4, 2)`` [Pa] at knot times, linear in between and held outside."""

    times: FloatArray  # (K,)
    pressures: FloatArray  # (K, 4, 2)

    def __call__(self, t: ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=float)
        flat = self.pressures.reshape(len(self.times), -1)
        out = np.stack([np.interp(t, self.times, flat[:, j]) for j in range(flat.shape[1])], axis=-1)
        return out.reshape(t.shape + (4, 2))

    @staticmethod
    def constant(pressures: ArrayLike) -> "LoadProfile":
        return LoadProfile(np.array([0.0]), np.asarray(pressures, dtype=float).reshape(1, 4, 2))


@dataclass
class RunLog:
    """A closed-loop run: per tick and per plant sub-step."""

    machine: Machine
    label: str
    tick_times: FloatArray  # (T,)
    q: FloatArray  # (T+1, 4) plant state at each tick and at the end
    q_ref: FloatArray  # (T+1, 4) reference at the same times
    step_ms: FloatArray  # (T,) wall time of the controller's step
    iterations: FloatArray  # (T,)
    ok: NDArray[np.bool_]  # (T,)
    codes: NDArray[np.int64]  # (T,)
    sub_times: FloatArray  # (S,)
    command: FloatArray  # (S, 4) commanded velocities (valve references)
    applied: FloatArray  # (S, 4) after the pump's saturation
    pressures: FloatArray  # (S, 4, 2)
    flow: FloatArray  # (S,) flow the opened valves demand [m^3/s]
    power: FloatArray  # (S,) power they demand [W]
    sub_q: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))  # (S, 4) state at each sub-step's end

    @property
    def flow_ratio(self) -> FloatArray:
        return self.flow / self.machine.hydraulics.pump_flow_max

    @property
    def power_ratio(self) -> FloatArray:
        return self.power / self.machine.hydraulics.power_max

    @property
    def velocity_ratio(self) -> FloatArray:
        """Largest |command| / velocity limit over the actuators, per sub-step."""
        return np.max(np.abs(self.command) / self.machine.hydraulics.velocity_max, axis=-1)

    @property
    def max_violation_ratio(self) -> float:
        """Largest flow or power demand over its limit, as a fraction of the limit (0 if none)."""
        return max(0.0, float(max(self.flow_ratio.max(), self.power_ratio.max())) - 1.0)

    @property
    def stroke_excess(self) -> float:
        """Largest distance [m] any cylinder went beyond its stroke during the run (0 if none)."""
        lengths = np.concatenate([self.q[:1, 1:], self.sub_q[:, 1:]])
        beyond = np.maximum(self.machine.length_min - lengths, lengths - self.machine.length_max)
        return max(0.0, float(beyond.max()))

    @property
    def tracking_error(self) -> FloatArray:
        """|q - q_ref| per tick, (T+1, 4)."""
        return np.abs(self.q - self.q_ref)


class KinematicPlant:
    """The machine model as plant: valve lag, pump saturation, swing acceleration, ``q' = v``."""

    def __init__(self, machine: Machine, q0: ArrayLike, load: LoadProfile, substep: float = 0.01):
        self.machine = machine
        self.q = np.asarray(q0, dtype=float).copy()
        self.load = load
        self.substep = substep
        self.time = 0.0
        self.spool = np.zeros(4)  # lagged valve openings, as velocities
        self.rate = np.zeros(4)  # what the actuators move at
        self.swing_accel = np.radians(machine.spec.swing.max_acceleration)  # the file gives deg/s^2

    def hold(self, command: FloatArray, duration: float) -> dict[str, FloatArray]:
        """Hold a velocity command for ``duration`` seconds; returns the sub-step records."""
        hyd = self.machine.hydraulics
        count = max(1, int(round(duration / self.substep)))
        h = duration / count
        times = self.time + h * np.arange(count)
        p = self.load(times)  # (count, 4, 2)
        cmd = np.broadcast_to(command, (count, 4))
        # the spool's lag is linear: its openings at the sub-step ends in one go
        decay = np.exp(-h / hyd.time_constant) ** np.arange(1, count + 1)[:, None]
        spool = command + (self.spool - command) * decay
        saturated, _ = hyd.saturate(spool, p)
        applied = saturated.copy()
        limit = self.swing_accel * h
        swing = self.rate[0]
        for k in range(count):  # the swing's rate limit depends on the rate before: sub-step by sub-step
            swing += min(max(float(saturated[k, 0]) - swing, -limit), limit)
            applied[k, 0] = swing
        q = self.q + h * np.cumsum(applied, axis=0)
        self.q = q[-1].copy()
        self.spool = spool[-1].copy()
        self.rate = applied[-1].copy()
        self.time += duration
        return dict(times=times, command=cmd.copy(), applied=applied, pressures=p, flow=hyd.pump_flow(spool),
                    power=hyd.power(spool, p), q=q)


def closed_loop(controller: MpcPlugin, reference: Trajectory, load: LoadProfile, steps: int,
                q0: ArrayLike | None = None, tick: float | None = None, label: str = "") -> RunLog:
    """Run ``controller`` against the plant for ``steps`` ticks from ``q0`` (default: the reference start)."""
    machine = controller.machine
    tick = tick if tick is not None else controller.config.tick
    q0 = reference.q[0] if q0 is None else np.asarray(q0, dtype=float)
    plant = KinematicPlant(machine, q0, load)
    controller.reset()
    states, step_ms, iterations, ok, codes, subs = [plant.q.copy()], [], [], [], [], []
    times = tick * np.arange(steps)
    for t in times:
        start = _time.perf_counter()
        result = controller.step(float(t), plant.q, load(t), reference, float(t), q_rate=plant.rate)
        step_ms.append((_time.perf_counter() - start) * 1e3)
        iterations.append(result.iterations)
        ok.append(result.ok)
        codes.append(int(result.code))
        subs.append(plant.hold(result.command, tick))
        states.append(plant.q.copy())
    joined = {key: np.concatenate([s[key] for s in subs]) for key in subs[0]}
    return RunLog(machine=machine, label=label or controller.name, tick_times=times, q=np.array(states),
                  q_ref=reference.sample(np.append(times, steps * tick)), step_ms=np.array(step_ms),
                  iterations=np.array(iterations, dtype=float), ok=np.array(ok), codes=np.array(codes),
                  sub_times=joined["times"], command=joined["command"], applied=joined["applied"],
                  pressures=joined["pressures"], flow=joined["flow"], power=joined["power"], sub_q=joined["q"])
