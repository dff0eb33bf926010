"""A CAN backend and the emulated machine on one virtual bus, in lockstep: the rig of the CAN tests."""

from __future__ import annotations

import math

import numpy as np

from earthcut.backends.can.injection import Injection
from earthcut.backends.can.rig import LockstepRig, lockstep_rig
from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.messages import ActuatorCommand


class Rig(LockstepRig):
    def drive(self, velocities, seconds: float, tick: float = 0.1, hold: float = 0.2) -> None:
        """The executive's loop: a command each tick, then advance."""
        u = np.asarray(velocities, dtype=float)
        end = self.backend.now() + seconds
        while self.backend.now() < end - 1e-9:
            self.backend.command(ActuatorCommand(self.backend.now(), u, hold))
            self.backend.advance(tick)


def make_rig(machine, *, config: dict | None = None, injections=(), sim_config: dict | None = None,
             log_dir=None, start: bool = True) -> Rig:
    site = scenarios.flat_site()
    sim = SimBackend(machine, site, scenarios.quiet(noise_scale=1.0, repose_rate=0.0, **(sim_config or {})), seed=0)
    sim.start()
    sim.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-90.0)))
    rig = Rig(**vars(lockstep_rig(machine, site, sim, config, injections)))
    if log_dir is not None:
        rig.backend.log_frames_to(log_dir)
    if start:
        rig.backend.start()
    return rig


def inject(rig: Rig, kind: str, frames=(), direction="tx", **kw) -> float:
    """Inject a fault starting now; returns its start time."""
    now = rig.emulator.now()
    rig.emulator.add(Injection(kind=kind, frames=tuple(frames), at_s=now, direction=direction, **kw))
    return now


class StepClock:
    """A clock that moves only when waited on, running the attached I/O cycles every 10 ms (no machine at all)."""

    drives_io = True

    def __init__(self, dt: float = 0.01):
        self.t, self.dt, self.cycles = 0.0, dt, []

    def now(self) -> float:
        return self.t

    def attach(self, cycle) -> None:
        self.cycles.append(cycle)

    def detach(self, cycle) -> None:
        if cycle in self.cycles:
            self.cycles.remove(cycle)

    def wait_until(self, t: float) -> None:
        while self.t < t - 1e-9:
            self.t = round(self.t + self.dt, 9)
            for cycle in list(self.cycles):
                cycle(self.t)


def step_until(rig: Rig, condition, limit: float, velocities=None) -> float | None:
    """Step the rig 10 ms at a time (commands each step, as a fast control loop) until ``condition()``; its time."""
    end = rig.backend.now() + limit
    while rig.backend.now() < end - 1e-9:
        if velocities is not None:
            rig.backend.command(ActuatorCommand(rig.backend.now(), np.asarray(velocities, float), 0.2))
        rig.backend.advance(0.01)
        if condition():
            return rig.backend.now()
    return None


def boom_rise(backend, seconds: float = 1.0, speed: float = 0.05) -> float:
    """Command the boom cylinder out at ``speed`` [m/s] for ``seconds`` through a started backend; how far it went [m]."""
    q0 = backend.state().q.copy()
    for _ in range(int(round(seconds / 0.1))):
        backend.command(ActuatorCommand(backend.now(), np.array([0.0, speed, 0.0, 0.0]), 0.3))
        backend.advance(0.1)
    return float(backend.state().q[1] - q0[1])
