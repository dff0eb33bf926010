"""What the leaves of a tree may use while it runs: the machine model, the backend, the plugins.

The executive builds a tree before any backend exists (``earthcut tree`` never starts
one), so every leaf holds the same :class:`MissionContext` and the runner fills it in
(:meth:`MissionContext.bind`) just before the first tick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from earthcut.backends.base import Backend
from earthcut.model.machine import Machine
from earthcut.model.localisation import BaseCorrection
from earthcut.plugins.base import Plugin

from .telemetry import MissionLog


class NotBound(RuntimeError):
    """A leaf asked for the backend before the runner bound one."""


@dataclass
class MissionContext:
    """Shared by all leaves of one tree; empty until the runner binds a backend."""

    machine: Machine | None = None
    backend: Backend | None = None
    plugins: dict[str, Plugin] = field(default_factory=dict)
    #: what the leaves record for the report and the progress display
    log: MissionLog = field(default_factory=MissionLog)
    #: odometry -> estimated crawler pose, from relocalisation after each move; applied to every state and
    #: scan the leaves read (:func:`earthcut.behaviours.state.measured_state`)
    base_correction: BaseCorrection = field(default_factory=BaseCorrection)
    #: the sensors' extrinsics and the boom angle's zero error CalibrationLoaded? found (None: not yet, the
    #: machine file's): every measured state's boom angle is corrected by it (:func:`.state.measured_state`)
    extrinsics: Any = None
    #: False from a drive's start until the relocalisation after it: no scan posed from drifting odometry
    #: goes into the map
    localised: bool = True
    #: the mission's ``executive`` limits by name (``max_dig_cycles``, ...), for decorators that count by them
    limits: dict[str, int] = field(default_factory=dict)
    #: the profile last planned per (base index, plane swing): the planner's tip-grading hysteresis
    previous_kinds: dict[tuple[int, float], Any] = field(default_factory=dict)
    #: machine time the task has been held by a guard condition (AreaClear?) so far: the running actions' timing
    #: (a phase's reference time) leaves it out, so they continue where they were
    held_s: float = 0.0

    def bind(self, backend: Backend, plugins: dict[str, Plugin] | None = None) -> None:
        self.backend = backend
        self.machine = backend.machine
        self.plugins = dict(plugins or {})

    def require_backend(self) -> Backend:
        if self.backend is None:
            raise NotBound("no backend is bound to this tree yet (the runner binds one before the first tick)")
        return self.backend

    def require_machine(self) -> Machine:
        if self.machine is None:
            raise NotBound("no machine model is bound to this tree")
        return self.machine

    def now(self) -> float:
        """Machine time [s] (the backend's clock)."""
        return self.require_backend().now()
