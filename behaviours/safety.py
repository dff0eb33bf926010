"""Safety conditions that guard the whole excavation (the SafetyGuard's checks)."""

from __future__ import annotations

from py_trees.common import Status
from pydantic import Field

from earthcut.backends.base import Backend
from earthcut.model.messages import Fault, FaultSeverity

from . import keys
from .leaf import Leaf, LeafConfig, Port


def stopping_faults(backend: Backend) -> list[Fault]:
    """The backend's faults that stopped the machine, oldest first."""
    return [f for f in backend.faults() if f.severity >= FaultSeverity.STOP]


class EstopClear(Leaf):
    """SUCCESS while the backend has raised no stopping fault (an e-stop is one).

    Every tick:

    ==========================================  ===========================================
    the backend's faults since start            answer
    ==========================================  ===========================================
    none of severity STOP or above              SUCCESS, "clear"
    one or more (an e-stop, a bus or sensor     FAILURE, naming the latest (source, message,
    fault that stopped the machine)             code); it stays FAILURE: faults are kept
    ==========================================  ===========================================
    """

    condition = True
    summary = "no e-stop or stopping fault since start"

    def update(self) -> Status:
        stopping = stopping_faults(self.context.require_backend())
        if stopping:
            last = stopping[-1]
            self.feedback_message = f"stopped by {last.source}: {last.message} (fault {last.code})"
            return Status.FAILURE
        self.feedback_message = "clear"
        return Status.SUCCESS


class SensorsFresh(Leaf):
    """SUCCESS while every LiDAR has delivered a scan within ``max_age`` of machine time.

    The LiDARs are ``sensors`` (by default both of the machine file's). Until the first
    scans arrive a grace of ``max_age`` from the first tick applies; after that a sensor
    that falls silent fails the check, and with it the safety guard over the task.

    Every tick, per LiDAR of ``sensors`` (age: machine time since its newest scan, or since
    the first tick while it has sent none):

    ==========================================  ===========================================
    ages                                        answer
    ==========================================  ===========================================
    every age <= ``max_age``                    SUCCESS ("waiting for the first LiDAR scans"
                                                until any arrived)
    any age > ``max_age``                       FAILURE, naming each stale LiDAR and its age
    ==========================================  ===========================================
    """

    condition = True
    summary = "LiDAR scans are recent"
    INPUT_PORTS = {"scan_times": Port(keys.LAST_SCAN_TIME, "newest scan time per LiDAR [s]")}

    class Config(LeafConfig):
        max_age: float = Field(0.5, gt=0, description="oldest acceptable scan [s]")
        sensors: tuple[str, ...] = Field(("cabin_lidar", "boom_lidar"), min_length=1,
                                         description="LiDARs that must keep delivering (mount names)")

    _first_tick: float | None = None

    def update(self) -> Status:
        now = self.context.now()
        if self._first_tick is None:
            self._first_tick = now
        sensors = self.config.sensors
        try:
            times = self.read("scan_times")
        except KeyError:
            times = {}
        stale = [s for s in sensors if now - times.get(s, self._first_tick) > self.config.max_age + 1e-9]
        if stale:
            ages = ", ".join(f"{s} {now - times[s]:.2f} s" if s in times else f"{s} never" for s in stale)
            self.feedback_message = f"stale LiDAR: {ages} (limit {self.config.max_age:g} s)"
            return Status.FAILURE
        self.feedback_message = "LiDAR scans fresh" if times else "waiting for the first LiDAR scans"
        return Status.SUCCESS
