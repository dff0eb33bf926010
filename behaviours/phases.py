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
Cut: relief pressure held, the     neutral sent; target raised over the spot;
  edge still or riding high, or      FAILURE ``HARD_GROUND``
  again where a cut held it before
stopped from above (INVALID)       neutral sent
================================  ==========================================
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from py_trees.common import Status
from pydantic import Field

from earthcut.model.hard_ground import FlooredTarget, HardSpot
from earthcut.model.messages import MachineState
from earthcut.model.units import degrees
from earthcut.plugins.planning.results import CyclePlan

from . import keys
from .errors import TaskError
from .hard_ground import StallWatch, repeated
from .leaf import Leaf, LeafConfig, Port
from .reference_tracking import ZONES_PORT, EndTolerance, ReferenceTracker, neutral
from .state import estimated_state
from .telemetry import PhaseRecord


class TrackPhase(Leaf):
    """Track one phase of the cycle plan with the MPC (base of the five phase nodes)."""

    phase: ClassVar[str] = ""
    requires = ("mpc",)
    INPUT_PORTS = {
        "plan": Port(keys.CYCLE_PLAN, "the cycle plan (PlanCycle's)"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
        "zones": ZONES_PORT,
    }
    OUTPUT_PORTS = {"command": Port(keys.MACHINE_COMMAND, "velocities commanded this tick")}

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
        state = estimated_state(self)
        stopped = self._watch(state)
        if stopped is not None:
            return stopped
        step = self._tracker.step(state)
        record = self._record
        assert record is not None
        record.ticks += 1
        record.max_mpc_ms = max(record.max_mpc_ms, step.step_ms)
        if step.status != Status.RUNNING:
            return self._finish(step.status, step.code, step.text)
        self.write("command", step.command)
        self.feedback_message = step.text
        return Status.RUNNING

    def _watch(self, state: MachineState) -> Status | None:
        """A phase's own check of the machine each tick before the MPC step; a status ends the phase."""
        return None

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
    """Phase 2: the digging profile (normal digging) or the grading pass (tip grading).

    Watches for ground the bucket cannot cut (:mod:`.hard_ground`): relief pressure on boom,
    stick or bucket held ``stall_hold_s`` with the edge standing still, or riding
    ``stall_lift`` above its path, or held again where an earlier cycle's cut held it at the
    same height (no progress), fails the cut with ``HARD_GROUND``, records the spot, and raises the target there to the edge's height
    (:class:`~earthcut.model.hard_ground.FlooredTarget`), so no later cycle plans below it.
    """

    phase = "cut"
    summary = "phase 2: the cut or grading pass (MPC); hard ground stops it and raises the target there"
    INPUT_PORTS = {**TrackPhase.INPUT_PORTS, "target": Port(keys.TARGET, "target landscape")}
    # read and written: two ports (py_trees' ports are inputs or outputs) on the one key; a tree remaps both
    OUTPUT_PORTS = {**TrackPhase.OUTPUT_PORTS,
                    "raised_target": Port(keys.TARGET, "the target, raised over hard ground found (where `target` "
                                                       "is read: remap both together)")}

    class Config(TrackPhase.Config):
        stall_pressure: float = Field(0.95, gt=0.5, le=1.0,
                                      description="share of the relief pressure that counts as pushing at relief")
        stall_hold_s: float = Field(1.0, gt=0.0, le=10.0,
                                    description="relief held this long with the edge still: hard ground [s]")
        stall_progress: float = Field(0.05, gt=0.0, le=0.5,
                                      description="the edge moving less than this while it holds is standing still [m]")
        stall_lift: float = Field(0.08, gt=0.0, le=1.0,
                                  description="the edge this far above its planned path (where it passes nearest "
                                              "in plan view) while it holds rides on hard ground [m]")
        hard_radius: float = Field(0.75, gt=0.0, le=5.0,
                                   description="the ground within this of the stalled edge is taken as hard [m]")

    def initialise(self) -> None:
        super().initialise()
        machine = self.context.require_machine()
        c = self.config
        self._stall = StallWatch(machine.hydraulics.relief_pressure, c.stall_pressure, c.stall_hold_s,
                                 c.stall_progress, c.stall_lift)
        self._path: np.ndarray | None = None

    def _watch(self, state: MachineState) -> Status | None:
        if self._tracker is None:
            return None
        kin = self.context.require_machine().kinematics
        tip = kin.tip_position(state.q, state.base)
        if self._path is None:  # the planned tip path, sampled once: what the edge should cut along
            reference = self._tracker.reference
            self._path = kin.tip_position(reference.sample(np.linspace(0.0, reference.duration, 200)), state.base)
        # height over the path where it passes nearest in plan view (not at the same time: a cut at relief lags)
        nearest = int(np.argmin(np.hypot(self._path[:, 0] - tip[0], self._path[:, 1] - tip[1])))
        stall = self._stall.update(state.time, state.pressures, tip, state.pressures_valid,
                                   above=float(tip[2] - self._path[nearest, 2]))
        if stall is not None:
            return self._hard(state, stall.tip, self._stall.describe(stall))
        episode = self._stall.held()
        if episode is None:
            return None
        episodes = self.context.log.relief_episodes
        earlier = repeated(episode, episodes, before=self._start)
        episodes.append(episode)
        if earlier is None:
            return None
        return self._hard(state, np.array([episode.x, episode.y, episode.z]),
                          f"relief held {self.config.stall_hold_s:.1f} s again at ({episode.x:.2f}, {episode.y:.2f}, "
                          f"{episode.z:.2f}) m, where the cut of {earlier.time:.0f} s held it with the edge "
                          f"{abs(episode.z - earlier.z) * 100:.0f} mm higher or lower: the ground is no lower")

    def _hard(self, state: MachineState, edge: np.ndarray, why: str) -> Status:
        """Hard ground found at ``edge``: the spot recorded, the target raised over it, the cut failed."""
        spot = HardSpot(float(edge[0]), float(edge[1]), float(edge[2]), self.config.hard_radius, state.time,
                        self.context.log.base_index)
        self.write("raised_target", FlooredTarget.over(self.read("target")).with_spot(spot))
        self.context.log.hard_spots.append(spot)
        return self._finish(Status.FAILURE, TaskError.HARD_GROUND,
                            f"{why}: hard ground; the target is raised to {spot.z:.2f} m within {spot.radius:.2f} m "
                            f"of it")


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
