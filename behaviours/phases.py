"""The five phases of a dig cycle as tree nodes: ``Approach``, ``Cut``, ``Lift``, ``Convey``, ``Dump``.

Each tracks its phase of the cycle plan on the blackboard (written by ``PlanCycle``)
with the MPC plugin, one MPC step per tick: the MPC plans from the estimated state,
the first tick's worth of its local trajectory goes to the backend as a velocity
command (valid for ``hold`` seconds, so a stalled tree leaves the valves neutral).
Normal digging and tip grading share these nodes.

Lifecycle and truth table, per tick:

================================  ==========================================
situation                         answer
================================  ==========================================
no plan on the blackboard          FAILURE ``NO_PLAN``
MPC returns a safe stop            neutral sent; FAILURE ``MPC_SAFE_STOP``
reference time < its duration      command sent; RUNNING
reference done, state within end   command sent; SUCCESS
  tolerance
reference done, not yet at end     command sent; RUNNING (settling)
past ``time_factor`` x planned     neutral sent; FAILURE ``PHASE_TIMEOUT``
  + ``time_slack``
stopped from above (INVALID)       neutral sent
================================  ==========================================
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.units import degrees
from earthcut.plugins.planning.results import CyclePlan

from . import keys
from .errors import TaskError
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import EndTolerance, ReferenceTracker, neutral
from .state import estimated_state
from .telemetry import PhaseRecord


class TrackPhase(Leaf):
    """Track one phase of the cycle plan with the MPC (base of the five phase nodes)."""

    phase: ClassVar[str] = ""
    requires = ("mpc",)
    inputs = {
        "plan": Port(keys.CYCLE_PLAN, "the cycle plan (PlanCycle's)"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
    }
    outputs = {"command": Port(keys.MACHINE_COMMAND, "velocities commanded this tick")}

    class Config(LeafConfig):
        swing_tolerance: degrees(gt=0, le=30) = Field(3.0, description="swing within this of the phase's end [deg]")
        length_tolerance: float = Field(0.03, gt=0, le=0.5, description="cylinders within this of the end [m]")
        time_factor: float = Field(2.0, ge=1.0, description="a phase may take this many times its planned duration")
        time_slack: float = Field(5.0, ge=0.0, description="... plus this many seconds [s]")

    def initialise(self) -> None:
        self._record: PhaseRecord | None = None
        self._tracker: ReferenceTracker | None = None
        try:
            plan: CyclePlan = self.read("plan")
        except KeyError:
            plan = None
        if plan is None or not plan.ok:
            return
        reference = plan.phase(self.phase)
        self._start = self.context.now()
        c = self.config
        tolerance = EndTolerance(c.swing_tolerance, c.length_tolerance, c.time_factor, c.time_slack)
        self._tracker = ReferenceTracker(self, reference, self._start, tolerance, label=self.phase)
        self._record = self.context.log.begin_phase(self.phase, self._start, reference.duration)

    def update(self) -> Status:
        if self._tracker is None:
            return self._finish(Status.FAILURE, TaskError.NO_PLAN, "no cycle plan to track")
        step = self._tracker.step(estimated_state(self))
        record = self._record
        assert record is not None
        record.ticks += 1
        record.max_mpc_ms = max(record.max_mpc_ms, step.step_ms)
        if step.status != Status.RUNNING:
            return self._finish(step.status, step.code, step.text)
        self.write("command", step.command)
        self.feedback_message = step.text
        return Status.RUNNING

    def _finish(self, status: Status, code: TaskError, text: str) -> Status:
        now = self.context.now()
        if status != Status.SUCCESS:
            neutral(self)
            self.write("command", np.zeros(4))
            self.feedback_message = f"{code.tag()} {text}"
        else:
            self.feedback_message = f"{self.phase} done in {now - self._start:.1f} s"
        record = self._record
        if record is not None:
            record.end, record.code, record.reason = now, int(code), text
            record.status = "success" if status == Status.SUCCESS else "failure"
        cycle = self.context.log.current_cycle
        if cycle is not None and (status != Status.SUCCESS or self.phase == "dump"):
            cycle.status = "success" if status == Status.SUCCESS else "failure"
            cycle.end = now
        return status

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and getattr(self, "_record", None) is not None \
                and self._record.status == "running":
            neutral(self)
            self._record.end, self._record.status, self._record.reason = self.context.now(), "stopped", "stopped"
            cycle = self.context.log.current_cycle
            if cycle is not None and cycle.status == "running":
                cycle.status, cycle.end = "stopped", self.context.now()


class Approach(TrackPhase):
    """Phase 1: from where the arm is to the point of attack, clear of the ground."""

    phase = "approach"
    summary = "phase 1: to the point of attack (MPC)"


class Cut(TrackPhase):
    """Phase 2: the digging profile (normal digging) or the grading pass (tip grading)."""

    phase = "cut"
    summary = "phase 2: the cut or grading pass (MPC)"


class Lift(TrackPhase):
    """Phase 3: out of the ground with the bucket full, without spilling."""

    phase = "lift"
    summary = "phase 3: lift out, holding the soil (MPC)"


class Convey(TrackPhase):
    """Phase 4: swing to the dump site without spilling."""

    phase = "convey"
    summary = "phase 4: swing to the dump site (MPC)"


class Dump(TrackPhase):
    """Phase 5: open the bucket over the dump site."""

    phase = "dump"
    summary = "phase 5: open the bucket over the dump site (MPC)"
