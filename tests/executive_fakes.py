"""Test doubles for the executive tests: a fake backend, fake plugins and recording leaves.

Tests inject these into a registry (:func:`fake_registry`) so that they depend neither
on the real simulator nor on plugins that other issues are still writing.
"""

from __future__ import annotations

import os
import signal
from typing import ClassVar

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.backends.base import Backend, BackendConfig, SiteSetup
from earthcut.behaviours.leaf import Leaf, LeafConfig, Unbuilt
from earthcut.executive.registry import Registry
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.machine import Machine
from earthcut.model.messages import Fault, FaultSeverity, MachineState
from earthcut.plugins.base import Plugin, PluginConfig


class FakeBackend(Backend):
    """A clock and a fault list; records start/stop/advance calls."""

    name = "fake"

    class Config(BackendConfig):
        fault_at: float | None = Field(None, description="raise a STOP fault at this machine time [s]")
        start_time: float = 100.0

    instances: ClassVar[list["FakeBackend"]] = []

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.t = self.config.start_time
        self.calls: list[str] = []
        self._faults: list[Fault] = []
        self.advanced = 0.0
        FakeBackend.instances.append(self)

    def start(self) -> None:
        self.calls.append("start")

    def stop(self) -> None:
        self.calls.append("stop")

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt
        self.advanced += dt
        fault_at = self.config.fault_at
        if fault_at is not None and not self._faults and self.t - self.config.start_time >= fault_at - 1e-9:
            self._faults.append(Fault(7, "hydraulics", "pressure sensor lost", self.t, FaultSeverity.STOP))

    def state(self) -> MachineState:
        return MachineState(self.t, np.zeros(4), np.zeros(4), np.zeros((4, 2)))

    def lidar_scans(self):
        return []

    def capture_stereo(self):
        return None

    def command(self, command) -> None:
        self.calls.append("command")

    def drive_base(self, target) -> None:
        self.calls.append("drive_base")

    def estop(self, reason: str) -> None:
        self._faults.append(Fault(1, "estop", reason, self.t, FaultSeverity.STOP))

    def faults(self) -> list[Fault]:
        return list(self._faults)


def fake_backend(machine: Machine, **config) -> FakeBackend:
    """A :class:`FakeBackend` on a tiny flat site, with ``config`` for its Config."""
    site = SiteSetup(GridSpec((0, 0), 1.0, (2, 2)), np.zeros((2, 2)), BasePose(), (0.0, 0.0, 1.0))
    return FakeBackend(machine, site, FakeBackend.Config(**config))


class FakeMapper(Plugin):
    family = "mapping"

    class Config(PluginConfig):
        cell: float = Field(0.4, gt=0, description="[m]")


class FakePlanner(Plugin):
    family = "planning"


class FakeMpc(Plugin):
    family = "mpc"

    class Config(PluginConfig):
        horizon: int = Field(20, ge=1)


class Survey(Unbuilt):
    """A declared leaf whose behaviour is not built (every real leaf is): for the unbuilt-leaf machinery."""

    issue = "a survey issue (test)"
    requires = ("inspection",)
    summary = "a leaf declared but not built"

    class Config(LeafConfig):
        passes: int = Field(1, ge=1)


class Recorder(Leaf):
    """RUNNING for ``ticks`` ticks (-1: for ever), then SUCCESS; logs initialise/terminate calls."""

    #: (what, name, status) of each initialise and terminate (not ``log``: that is PortsMixin's logging method)
    calls: ClassVar[list[tuple[str, str, str]]] = []

    class Config(LeafConfig):
        ticks: int = -1

    def initialise(self) -> None:
        self.count = 0
        Recorder.calls.append(("initialise", self.name, ""))

    def update(self) -> Status:
        self.count += 1
        self.feedback_message = f"tick {self.count}"
        if self.config.ticks >= 0 and self.count >= self.config.ticks:
            return Status.SUCCESS
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        Recorder.calls.append(("terminate", self.name, new_status.value))

    @classmethod
    def terminated(cls, status: str = "INVALID") -> list[str]:
        return [name for what, name, s in cls.calls if what == "terminate" and s == status]


class SignalSelf(Leaf):
    """Sends ``signal`` to this very process on its ``at_tick``-th tick, then keeps RUNNING."""

    class Config(LeafConfig):
        at_tick: int = 3
        signal: str = "SIGTERM"

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        self.count += 1
        if self.count == self.config.at_tick:
            os.kill(os.getpid(), getattr(signal, self.config.signal))
        self.feedback_message = f"tick {self.count}"
        return Status.RUNNING


class Explode(Leaf):
    """Raises on its first tick (a bug in a behaviour)."""

    def update(self) -> Status:
        raise RuntimeError("boom")


def fake_registry() -> Registry:
    """The installed entry points with the plugins, the sim backend and test leaves replaced by fakes."""
    registry = Registry()
    registry.add("mapping", "kalman_grid", FakeMapper)
    registry.add("planning", "dfs_astar", FakePlanner)
    registry.add("mpc", "osqp", FakeMpc)
    registry.add("backends", "sim", FakeBackend)
    registry.add("backends", "fake", FakeBackend)
    registry.add("behaviours", "Recorder", Recorder)
    registry.add("behaviours", "SignalSelf", SignalSelf)
    registry.add("behaviours", "Explode", Explode)
    registry.add("behaviours", "Survey", Survey)
    return registry
