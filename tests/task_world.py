"""A scripted world for driving the real task tree through every branch, without the simulator.

* :class:`KinematicBackend` integrates the commanded velocities exactly (``q += u dt``)
  and delivers empty LiDAR revolutions on time; it removes soil when the arm passes
  through the end of a planned cut (as a bucket would), so "digging" is something the
  phases have to *do*, not something a test declares.
* :class:`SoilLevel` is the landscape: one excess height of soil above the target over
  the whole ROI, lowered by each cut and raised by scripted landslips.
* :class:`ScriptedMapper` answers the tree's map questions from it; :class:`ScriptedPlanner`
  plans five short phases that go to distinct configurations and records what kind it
  was asked for; :class:`TrackingMpc` is feed-forward plus proportional feedback, and
  can be told to fail in one phase.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import py_trees

from earthcut.backends.base import Backend, BackendConfig, SiteSetup
from earthcut.model.frames import BasePose, Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import ActuatorCommand, CameraIntrinsics, Fault, LidarScan, MachineState, StereoPair
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.base import Plugin
from earthcut.plugins.inspection.base import InspectionCapture, Reconstruction, roi_grid
from earthcut.plugins.mapping.results import ErrorStats, UpdateStats
from earthcut.plugins.mpc.result import LocalTrajectory, MpcError, MpcResult, safe_stop
from earthcut.plugins.planning.results import PHASES, CyclePlan, Outcome


@dataclass
class SoilLevel:
    """Soil above the target over the ROI [m]; cuts remove, landslips add."""

    excess: float
    removal: dict[str, float] = field(default_factory=lambda: {"normal_digging": 0.3, "tip_grading": 0.12})
    landslip_after_cycle: int | None = None  # add `landslip` once this many cuts are done
    landslip: float = 0.0
    map_blind: float = 0.0  # soil the LiDAR map does not see (until an inspection is fused into it)
    landslip_after_inspections: int | tuple[int, ...] | None = None  # add `landslip` once this many inspections
    #                                                                      are done (at each count of a tuple)
    cuts: int = 0
    pending: float = 0.0  # what the planned cut under way will remove

    def cut_done(self) -> None:
        self.excess = max(self.excess - self.pending, 0.0)
        self.map_blind = min(self.map_blind, self.excess)
        self.pending = 0.0
        self.cuts += 1
        if self.landslip_after_cycle is not None and self.cuts == self.landslip_after_cycle:
            self.excess += self.landslip


class KinematicBackend(Backend):
    """``q' = u`` exactly, LiDAR revolutions at 10 Hz, the cut's soil removed at the cut's end."""

    name = "kinematic"

    def __init__(self, machine, world: SoilLevel, q0: np.ndarray, stroke_breach_at: float | None = None):
        site = SiteSetup(GridSpec((-6.0, -7.0), 0.5, (28, 36)), np.zeros((28, 36)), BasePose(), (2.0, -5.0, 1.5))
        super().__init__(machine, site, BackendConfig())
        self.world = world
        self.q = np.array(q0, dtype=float)
        self.t = 0.0
        self.commands: list[ActuatorCommand] = []
        self.cut_end: np.ndarray | None = None
        self.stroke_breach_at = stroke_breach_at
        self._last_scan = 0.0
        self._last_pair = -np.inf
        self.pairs: list[StereoPair] = []
        self.rate = np.zeros(4)
        self.stopped = False
        self.base = site.start
        self.driving_to: BasePose | None = None
        self.drives: list[BasePose] = []

    def start(self) -> None:
        pass

    def stop(self) -> None:
        self.stopped = True

    def now(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        u = np.zeros(4)
        if self.commands and self.t <= self.commands[-1].time + self.commands[-1].hold + 1e-9:
            u = self.commands[-1].velocities
        self.q = self.q + u * dt
        self.rate = np.array(u, dtype=float)
        if self.driving_to is not None:
            self.base, self.driving_to = self.driving_to, None
        self.t += dt
        if self.stroke_breach_at is not None and self.t >= self.stroke_breach_at:
            self.q[1] = self.machine.length_max[0] + 0.2  # a cylinder sensor jumps out of its stroke
            self.stroke_breach_at = None
        if self.cut_end is not None and np.abs(self.q - self.cut_end).max() < 0.05:
            self.world.cut_done()
            self.cut_end = None

    def state(self) -> MachineState:
        return MachineState(self.t, self.q.copy(), self.rate.copy(), np.full((4, 2), 50e5), base=self.base,
                            moving_base=self.driving_to is not None)

    def lidar_scans(self) -> list[LidarScan]:
        if self.t - self._last_scan < 0.1 - 1e-9:
            return []
        self._last_scan = self.t
        pose = BasePose().transform()
        return [LidarScan(name, self.t, np.zeros((0, 3)), pose, self.q.copy()) for name in ("cabin_lidar", "boom_lidar")]

    def capture_stereo(self) -> StereoPair | None:
        """A blank 16 x 12 pair at 2 Hz (the scripted inspection reads the soil level, not the images)."""
        if self.t - self._last_pair < 0.5 - 1e-9:
            return None
        self._last_pair = self.t
        image = np.zeros((12, 16), dtype=np.uint8)
        pair = StereoPair(self.t, image, image, CameraIntrinsics(16, 12, 10.0, 10.0, 7.5, 5.5), 0.3,
                          Transform(np.eye(3), np.zeros(3)), self.q.copy())
        self.pairs.append(pair)
        return pair

    def command(self, command: ActuatorCommand) -> None:
        self.commands.append(command)

    def drive_base(self, target) -> None:
        self.driving_to = target  # there at the next step (the scripted world has no travel)
        self.drives.append(target)

    def estop(self, reason: str) -> None:
        pass

    def faults(self) -> list[Fault]:
        return []


class ScriptedMapper(Plugin):
    family = "mapping"

    def __init__(self, machine, world: SoilLevel, grid: GridSpec):
        super().__init__(machine)
        self.world = world
        self.grid = grid

    def update(self, scans, swept_q=None, time=None, base=None) -> UpdateStats:
        return UpdateStats(time or 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def estimate(self) -> HeightMap:
        # flat ground for the workspace check; the soil level is answered by error_against
        return HeightMap(self.grid, np.zeros(self.grid.shape), np.full(self.grid.shape, 1e-4))

    def coverage(self, roi, max_variance=None) -> float:
        return 1.0

    def fuse(self, measurement: HeightMap) -> int:
        self.world.map_blind = 0.0  # the map now holds what the inspection saw
        return int(np.isfinite(measurement.heights).sum())

    def error_against(self, target, roi, tolerance) -> ErrorStats:
        below, above = tolerance if isinstance(tolerance, tuple) else (tolerance, tolerance)
        e = self.world.excess - self.world.map_blind
        within = 1.0 if -below <= e <= above else 0.0
        return ErrorStats(e, e, e, e, max(e, 0.0), 0.0, within, 1.0, 100, (below, above), mean_abs=abs(e),
                          p95_abs=abs(e))


class ScriptedPlanner(Plugin):
    """Five phases, each 1 s, through distinct configurations; remembers the kinds it was asked for."""

    family = "planning"

    def __init__(self, machine, world: SoilLevel, backend: KinematicBackend, fails_at=None):
        super().__init__(machine)
        self.world, self.backend = world, backend
        self.kinds: list[str] = []
        self.fails_at = fails_at  # base pose -> True where no cycle can be planned

    def plan_cycle(self, current, target, base, swing, start_q, dump_site, previous=None, *, kind=None,
                   region=None) -> CyclePlan:
        self.kinds.append(kind.value)
        if self.fails_at is not None and self.fails_at(base):
            return CyclePlan(Outcome.NO_FEASIBLE_PROFILE, "scripted: no grading pass reaches from this base")
        if self.world.excess <= 1e-9:
            return CyclePlan(Outcome.NOTHING_TO_DIG, "nothing above the target")
        mid = self.machine.mid_stroke()
        stops = [mid + np.array([swing, 0.05, 0.0, 0.0]), mid + np.array([swing, 0.05, 0.10, 0.05]),
                 mid + np.array([swing, -0.05, 0.10, 0.08]), mid + np.array([1.2, -0.05, 0.10, 0.08]),
                 mid + np.array([1.2, -0.05, 0.10, -0.2])]
        phases, previous_q = [], np.asarray(start_q, dtype=float)
        for name, q in zip(PHASES, stops):
            duration = max(1.0, float(np.max(np.abs(q - previous_q) / self.machine.hydraulics.reference_velocity)))
            phases.append(Trajectory(np.array([0.0, duration]), np.stack([previous_q, q]), f"scripted {name}"))
            previous_q = q
        self.world.pending = self.world.removal[kind.value]
        self.backend.cut_end = stops[1]
        return CyclePlan(Outcome.OK, "scripted", kind=kind, phases=tuple(phases), expected_volume=0.5)


class ScriptedInspection(Plugin):
    """Reconstructs the share as the target plus the soil really left (SoilLevel.excess), on a 10 cm grid."""

    family = "inspection"

    def __init__(self, machine, world: SoilLevel, bias: float = 0.0):
        super().__init__(machine)
        self.world = world
        self.bias = bias  # what it reports beyond the soil really there
        self.captures: list[InspectionCapture] = []

    def reconstruct(self, capture: InspectionCapture) -> Reconstruction:
        self.captures.append(capture)
        grid = roi_grid(capture.roi, 0.1, 0.0)
        heights = np.full(grid.shape, self.world.excess + self.bias)  # the quick mission's target is level at 0 m
        world = self.world
        after = world.landslip_after_inspections
        if after is not None and len(self.captures) in ((after,) if isinstance(after, int) else after):
            world.excess += world.landslip  # slips in right after this inspection has seen the share
        zeros = np.zeros(grid.shape)
        return Reconstruction(grid, heights, zeros + 1e-6, zeros, np.ones(grid.shape, dtype=np.int64),
                              [p.pose_prior for p in capture.pairs], {"total_s": 0.01})


class TrackingMpc(Plugin):
    """Feed-forward + P feedback; ``fail_in`` names a phase label substring that gets a safe stop."""

    family = "mpc"

    def __init__(self, machine, fail_in: str | None = None):
        super().__init__(machine)
        self.fail_in = fail_in

    def reset(self) -> None:
        pass

    def track(self, state: MachineState, reference: Trajectory, t_ref: float) -> MpcResult:
        if self.fail_in and self.fail_in in reference.label:
            return safe_stop(state.time, state.q, 0.04, 10, 0.2, MpcError.SOLVER_FAILED, "scripted failure")
        u = reference.velocity(t_ref) + 3.0 * (reference.sample(min(t_ref + 0.1, reference.duration)) - state.q)
        times = state.time + np.array([0.0, 0.1])
        trajectory = LocalTrajectory(times, np.stack([state.q, state.q + 0.1 * u]), u[None, :])
        return MpcResult(True, MpcError.NONE, "", trajectory, u, 0.2)


@dataclass
class ScriptedRun:
    """What a run of a mission's tree against the scripted world leaves to look at."""

    outcome: Any  # the runner's RunOutcome
    log: Any  # the MissionLog the leaves wrote
    backend: KinematicBackend
    planner: ScriptedPlanner
    inspection: ScriptedInspection


def run_scripted(mission, world: SoilLevel, max_duration: float, *, mpc_fail_in: str | None = None,
                 stroke_breach_at: float | None = None, inspection_bias: float = 0.0,
                 planner_fails_at=None) -> ScriptedRun:
    """The mission's own tree (as `earthcut run` builds it) ticked against the scripted world and plugins."""
    from earthcut.executive.mission.runtime import seed_blackboard
    from earthcut.executive.runner import RunSettings, run_tree
    from earthcut.executive.tree import build_tree

    py_trees.blackboard.Blackboard.clear()
    machine = mission.machine
    backend = KinematicBackend(machine, world, machine.mid_stroke(), stroke_breach_at)
    planner = ScriptedPlanner(machine, world, backend, planner_fails_at)
    inspection = ScriptedInspection(machine, world, inspection_bias)
    plugins = {"mapping": ScriptedMapper(machine, world, GridSpec((-6.0, -7.0), 0.5, (28, 36))),
               "planning": planner, "mpc": TrackingMpc(machine, mpc_fail_in), "inspection": inspection}
    context = mission.context()
    built = build_tree(mission.tree, context)
    context.bind(backend, plugins)
    outcome = run_tree(built.root, backend, RunSettings(10.0, max_duration), handle_signals=False,
                       before_first_tick=lambda: seed_blackboard(mission))
    return ScriptedRun(outcome, context.log, backend, planner, inspection)
