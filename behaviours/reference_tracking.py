"""Tracking a time-stamped reference with the MPC plugin, one MPC step per tick.

The dig-cycle phases and the inspection sweep move the arm the same way: the MPC
plans from the estimated state, the first tick's worth of its local trajectory goes
to the backend as a velocity command (valid for ``hold`` seconds, so a stalled tree
leaves the valves neutral), and the motion is done when the reference has run out and
the state is within tolerance of its end. :class:`ReferenceTracker` is that loop,
for a leaf to call from its ``update``. The MPC is called through the leaves' plugin gate
(:func:`~earthcut.behaviours.plugin_gate.guarded`): an MPC that raises, or answers with a
non-finite or misshapen command, gets the machine commanded neutral and the step a
FAILURE naming it (``PLUGIN_RAISED`` / ``PLUGIN_GARBAGE``), like a safe stop. On its first step the
tracker tells the MPC the site's zones (the leaf's ``zones`` port) and the machine's base pose
(``keep_out``), so the plan keeps out of them as the planner's path does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from py_trees.common import Status

from earthcut.model.frames import wrap_angle
from earthcut.model.messages import ActuatorCommand, MachineState
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc.base import MpcPlugin

from . import keys
from .errors import TaskError
from .leaf import Leaf, Port
from .plugin_gate import PluginFault

#: the port a tracking leaf declares for the site's zones, which the tracker passes to the MPC (``keep_out``)
ZONES_PORT = Port(keys.ZONES, "the site's zones: the MPC's plan keeps each part its stopping distance from them",
                  required=False)


def neutral(leaf: Leaf) -> None:
    """Valves to neutral now (a zero command; the backend also goes neutral when it expires)."""
    backend = leaf.context.require_backend()
    backend.command(ActuatorCommand(backend.now(), np.zeros(4), hold=0.2))


@dataclass(frozen=True)
class EndTolerance:
    """How close to a reference's last knot the state must come, and how long it may take."""

    swing: float = math.radians(3.0)  # rad
    length: float = 0.03  # m, each cylinder
    time_factor: float = 2.0  # the motion may take this many times the reference's duration
    time_slack: float = 5.0  # ... plus this many seconds


@dataclass(frozen=True)
class TrackStep:
    """One tick of tracking: the status, why it failed, the command sent and a sentence for the operator."""

    status: Status
    code: TaskError = TaskError.NONE
    text: str = ""
    command: np.ndarray | None = None
    step_ms: float = 0.0


class ReferenceTracker:
    """Tracks ``reference`` (started at machine time ``start``) with the leaf's MPC plugin."""

    def __init__(self, leaf: Leaf, reference: Trajectory, start: float, tolerance: EndTolerance,
                 label: str = "") -> None:
        self.leaf = leaf
        self.reference = reference
        self.start = start
        self.tolerance = tolerance
        self.label = label or reference.label
        self.deadline = start + tolerance.time_factor * reference.duration + tolerance.time_slack
        self._held = leaf.context.held_s  # the guard's holds from here on are left out of the reference time
        self.end = reference.q[-1]
        self.mpc: MpcPlugin = leaf.context.plugins["mpc"]  # type: ignore[assignment]
        self._track = leaf.guarded("mpc", "track", self.mpc)
        #: a fault of the MPC's reset(): the first step fails with it (valves neutral)
        self.fault: PluginFault | None = None
        try:
            leaf.guarded("mpc", "reset", self.mpc)()
            if hasattr(self.mpc, "bound_solve_time"):  # MpcPlugin's; a plugin not built on it sets no budget
                leaf.guarded("mpc", "bound_solve_time", self.mpc)(leaf.context.require_backend().realtime)
        except PluginFault as fault:
            self.fault = fault
        self._zones_told = False

    def _tell_zones(self, state: MachineState) -> None:
        """The site's zones (the leaf's ``zones`` port, if it has one) and where the machine stands, to the MPC."""
        self._zones_told = True
        if "zones" not in self.leaf.all_ports() or not hasattr(self.mpc, "keep_out"):
            return
        try:
            zones = self.leaf.read("zones")
        except KeyError:
            zones = None
        try:
            self.leaf.guarded("mpc", "keep_out", self.mpc)(zones, state.base)
        except PluginFault as fault:
            self.fault = fault

    def step(self, state: MachineState) -> TrackStep:
        """Send this tick's command; SUCCESS at the end, FAILURE (valves neutral) on a timeout, a safe stop or
        an MPC that raised or answered with garbage."""
        now = state.time - (self.leaf.context.held_s - self._held)  # held time (AreaClear?) left out
        t_ref = now - self.start
        if not self._zones_told:
            self._tell_zones(state)
        if self.fault is not None:
            return self._faulted(self.fault)
        if now > self.deadline + 1e-9:
            neutral(self.leaf)
            return TrackStep(Status.FAILURE, TaskError.PHASE_TIMEOUT,
                             f"{self.label} not at its end after {t_ref:.1f} s (planned "
                             f"{self.reference.duration:.1f} s); {self.distance_text(state.q)}")
        try:
            result = self._track(state, self.reference, t_ref)
        except PluginFault as fault:
            return self._faulted(fault)
        if not result.ok:
            neutral(self.leaf)
            return TrackStep(Status.FAILURE, TaskError.MPC_SAFE_STOP,
                             f"MPC safe stop {int(result.code)} {result.code.name}: {result.reason}",
                             step_ms=result.step_ms)
        command = result.actuator_command()
        self.leaf.context.require_backend().command(command)
        log = self.leaf.context.log
        log.sample(now, self.label, command.velocities, state.pressures,
                   self.reference.sample(min(t_ref, self.reference.duration)))
        if t_ref + 1e-9 >= self.reference.duration and self.at_end(state.q):
            return TrackStep(Status.SUCCESS, command=command.velocities, step_ms=result.step_ms)
        left = self.reference.duration - t_ref
        text = (f"{self.label}: {left:.1f} s of reference left" if left > 0 else
                f"{self.label}: settling, {self.distance_text(state.q)}")
        return TrackStep(Status.RUNNING, text=text, command=command.velocities, step_ms=result.step_ms)

    def _faulted(self, fault: PluginFault) -> TrackStep:
        """The MPC failed as a plugin: a stop (valves neutral), and the fault's code and text."""
        neutral(self.leaf)
        return TrackStep(Status.FAILURE, fault.code, f"{self.label}: {fault.text}")

    def at_end(self, q: np.ndarray) -> bool:
        swing_error = abs(float(wrap_angle(q[0] - self.end[0])))
        return swing_error <= self.tolerance.swing and bool(
            np.all(np.abs(q[1:] - self.end[1:]) <= self.tolerance.length))

    def distance_text(self, q: np.ndarray) -> str:
        swing = math.degrees(abs(float(wrap_angle(q[0] - self.end[0]))))
        lengths = np.abs(q[1:] - self.end[1:]) * 100
        return f"{swing:.1f} deg and {lengths.max():.1f} cm from the end"
