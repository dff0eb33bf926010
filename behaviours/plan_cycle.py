"""``PlanCycle``: the first node of a dig cycle — choose an excavation plane and plan its five phases.

The tree has already chosen the profile (this leaf's ``profile``: the TipGrading branch
asks for tip grading, NormalDig for normal digging); the leaf chooses *where*: among the
excavation planes covering this base location's share of the ROI (:mod:`earthcut.model.work_share`),
the one whose bucket strip holds the most soil above the target on the map, then the
next ones if the planner finds nothing to do there. The planner is told the share, so
it never attacks outside it.

Lifecycle:

* ``initialise`` — snapshot the map and the estimated configuration, hand the planning
  to a worker thread, note the machine time the plan is due;
* ``update`` — RUNNING (valves neutral, the arm holds) until the plan is ready: on a
  real machine (``backend.realtime``) as soon as the worker is done, within
  ``max_planning_time``; in simulation at exactly ``planning_time`` of machine time
  after the start, waiting for the worker if needed, so the same mission and seed
  give the same run whatever the CPU. Then SUCCESS with the plan on ``plan``, or
  FAILURE with a :class:`TaskError` code and the planner's sentence;
* ``terminate`` — a plan not collected is abandoned (the worker's answer is dropped).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from py_trees.common import Status

from earthcut.model.dump_area import DumpArea
from earthcut.model.frames import BasePose, wrap_angle
from earthcut.model.grid import HeightMap
from earthcut.model.levelling import level_base, levelled_function, levelled_heights
from earthcut.model.messages import ActuatorCommand
from earthcut.model.terrain import heights
from earthcut.model.work_share import WorkShare, polygon_contains
from earthcut.plugins.planning.base import PlanningPlugin
from earthcut.plugins.planning.results import CyclePlan, Outcome, ProfileKind

from . import keys
from .background import BackgroundJob, JobState
from .errors import TaskError
from .leaf import Leaf, Port
from .plan_cycle_config import PlanCycleConfig
from .plugin_gate import PluginFault
from .state import current_share, estimated_state

_KINDS = {"normal_digging": ProfileKind.NORMAL, "tip_grading": ProfileKind.TIP_GRADING}
#: planner outcomes with a task error of their own (any other failure is PLANNER_FAILED)
_FAILURES = {Outcome.NOTHING_TO_DIG: TaskError.NOTHING_TO_DIG, Outcome.DUMP_AREA_FULL: TaskError.DUMP_AREA_FULL}


@dataclass(frozen=True)
class PlaneChoice:
    """An excavation plane and the soil its bucket strip holds above the target (beyond tolerance)."""

    swing: float
    excess: float  # m^3 on the map


@dataclass(frozen=True)
class PlanAnswer:
    """What the worker hands back: the chosen plan (or the last failure) and the planes it tried."""

    plan: CyclePlan
    swing: float
    tried: tuple[tuple[float, str], ...]  # (swing, outcome name) per plane tried
    wall_ms: float


def rank_planes(share: WorkShare, estimate: HeightMap, target: Any, tolerance: float,
                bucket_width: float) -> list[PlaneChoice]:
    """The share's planes, most soil above ``target + tolerance`` in the bucket strip first."""
    grid = estimate.grid
    xs, ys = grid.centres()
    inside = share.contains(xs, ys) & np.isfinite(estimate.heights)
    if not inside.any() or not share.planes:
        return [PlaneChoice(s, 0.0) for s in share.planes]
    x, y = xs[inside], ys[inside]
    excess = np.maximum(estimate.heights[inside] - heights(target, x, y) - tolerance, 0.0) * grid.cell**2
    dx, dy = x - share.base.x, y - share.base.y
    bearing = np.arctan2(dy, dx) - share.base.yaw
    radius = np.maximum(np.hypot(dx, dy), 1e-6)
    choices = []
    for swing in share.planes:  # a few planes: the cells are vectorised
        lateral = np.abs(np.sin(wrap_angle(bearing - swing))) * radius
        ahead = np.cos(wrap_angle(bearing - swing)) > 0.0
        strip = ahead & (lateral <= 0.5 * bucket_width)
        choices.append(PlaneChoice(swing, float(excess[strip].sum())))
    return sorted(choices, key=lambda c: -c.excess)


class PlanCycle(Leaf):
    """Plan one dig cycle of the profile the tree chose, in the plane of the share with most soil left."""

    summary = "choose a plane of the share, plan the cycle's five phases"
    requires = ("planning",)
    INPUT_PORTS = {
        "elevation": Port(keys.ELEVATION_MAP, "current elevation estimate"),
        "target": Port(keys.TARGET, "target landscape"),
        "base": Port(keys.BASE_LOCATION, "base location being worked"),
        "shares": Port(keys.WORK_SHARES, "each base location's share of the ROI"),
        "dump_site": Port(keys.DUMP_SITE, "the dump area the planner chooses each load's landing in"),
        "tolerances": Port(keys.TOLERANCES, "the mission's tolerances"),
        "estimate": Port(keys.MACHINE_ESTIMATE, "filtered machine state"),
    }
    OUTPUT_PORTS = {
        "plan": Port(keys.CYCLE_PLAN, "the cycle plan the phase nodes track"),
        "command": Port(keys.MACHINE_COMMAND, "velocities commanded (zero: holding while planning)"),
    }

    Config = PlanCycleConfig

    def initialise(self) -> None:
        self._job: BackgroundJob[PlanAnswer] | None = None
        self._started = self.context.now()
        kind = _KINDS[self.config.profile]
        log = self.context.log
        self._cycle = log.begin_cycle(kind.value, self._started)
        try:
            estimate: HeightMap = self.read("elevation")
        except KeyError:
            self._early = (TaskError.NO_MAP, "no elevation map yet")
            return
        share = current_share(self)
        if share is None or share.empty:
            self._early = (TaskError.EMPTY_SHARE, "this base location has no part of the ROI to work")
            return
        self._early = None
        snapshot = HeightMap(estimate.grid, estimate.heights.copy(),
                             None if estimate.variance is None else estimate.variance.copy())
        state = estimated_state(self)
        dump_site = self.read("dump_site")
        job = dict(estimate=snapshot, target=self.read("target"), share=share, base=state.base,
                   start_q=np.array(state.q),
                   dump_site=dump_site if isinstance(dump_site, DumpArea) else tuple(dump_site), kind=kind,
                   tolerance=float(self.read("tolerances").final))
        self._job = BackgroundJob("planner", self._plan, self._started, **job)
        self.feedback_message = f"planning {self.config.profile.replace('_', ' ')}"

    def _plan(self, estimate: HeightMap, target: Any, share: WorkShare, base: BasePose, start_q: np.ndarray,
              dump_site: DumpArea | tuple[float, ...], kind: ProfileKind, tolerance: float) -> PlanAnswer:
        """Runs in the worker: plan in the best planes until one gives a cycle, from where the crawler stands
        (``base``: the estimated pose, not the base location's nominal one — a crawler stopped 10 cm off
        would cut 10 cm off)."""
        planner: PlanningPlugin = self.context.plugins["planning"]  # type: ignore[assignment]
        plan_cycle = self.guarded("planning", "plan_cycle", planner)  # a raise or a garbage plan: a PluginFault
        width = float(self.context.require_machine().spec.bucket.width)
        ranked = rank_planes(share, estimate, target, tolerance, width)[: self.config.max_planes]
        start = time.perf_counter()
        tried: list[tuple[float, str]] = []
        plan = CyclePlan(Outcome.NOTHING_TO_DIG, "no plane in this share")
        swing = float("nan")
        previous = self.context.previous_kinds
        base_index = share.index
        margin = self.config.region_margin
        region = lambda x, y: polygon_contains(share.polygon, np.asarray(x, float), np.asarray(y, float),  # noqa: E731
                                               edge=margin)
        if not base.level:  # planners plan for a level crawler: give them the ground as the tilted one sees it
            estimate = levelled_heights(estimate, base)
            target = levelled_function(lambda x, y, spec=target: heights(spec, x, y), base)
            if isinstance(dump_site, DumpArea) and isinstance(dump_site.floor, HeightMap):
                dump_site = dataclasses.replace(dump_site, floor=levelled_heights(dump_site.floor, base))
            base = level_base(base)
        for choice in ranked:
            plan = plan_cycle(estimate, target, base, choice.swing, start_q, dump_site,
                              previous=previous.get((base_index, round(choice.swing, 6))), kind=kind, region=region)
            swing = choice.swing
            tried.append((choice.swing, plan.outcome.name))
            if plan.ok:
                break
        return PlanAnswer(plan, swing, tuple(tried), (time.perf_counter() - start) * 1e3)

    def update(self) -> Status:
        cycle = self._cycle
        if self._early is not None:
            code, text = self._early
            return self._fail(code, text)
        self._hold()
        assert self._job is not None
        waited = self.context.now() - self._started
        state = self._job.state(self.context.require_backend(), self.config.planning_time,
                                self.config.max_planning_time)
        if state == JobState.TIMED_OUT:
            return self._fail(TaskError.PLANNING_TIMEOUT, f"no plan after {waited:.1f} s")
        if state == JobState.WAITING:
            self.feedback_message = f"planning ({waited:.1f} s)"
            return Status.RUNNING
        try:
            answer = self._job.result()
        except PluginFault as fault:  # the planner raised or planned garbage: no cycle, the reason recorded
            self._job = None
            return self._fail(fault.code, fault.text)
        self._job = None
        plan = answer.plan
        assert cycle is not None
        cycle.swing, cycle.outcome, cycle.message = answer.swing, plan.outcome.name, plan.message
        cycle.plan_ms = answer.wall_ms
        if not plan.ok:
            code = _FAILURES.get(plan.outcome, TaskError.PLANNER_FAILED)
            tried = ", ".join(f"{np.degrees(s):.0f} deg: {o}" for s, o in answer.tried)
            return self._fail(code, f"{plan.outcome.name}: {plan.message} (planes tried: {tried or 'none'})")
        cycle.planned_kind = plan.kind.value if plan.kind else ""
        cycle.expected_volume = plan.expected_volume
        if plan.landing is not None:
            cycle.landing = {name: float(getattr(plan.landing, name))
                             for name in ("x", "y", "release_z", "pile_height", "volume")}
        self.context.previous_kinds[(cycle.base_index, round(answer.swing, 6))] = plan.kind
        self.write("plan", plan)
        self.feedback_message = (f"cycle {cycle.index}: {cycle.planned_kind.replace('_', ' ')} at swing "
                                 f"{np.degrees(answer.swing):.0f} deg, {plan.expected_volume:.2f} m^3 expected")
        return Status.SUCCESS

    def _hold(self) -> None:
        backend = self.context.require_backend()
        backend.command(ActuatorCommand(self.context.now(), np.zeros(4), hold=0.2))
        self.write("command", np.zeros(4))

    def _fail(self, code: TaskError, text: str) -> Status:
        self.feedback_message = f"{code.tag()} {text}"
        if self._cycle is not None:
            self._cycle.status, self._cycle.end = "failure", self.context.now()
            if not self._cycle.message:
                self._cycle.outcome, self._cycle.message = code.name, text
        return Status.FAILURE

    def terminate(self, new_status: Status) -> None:
        if getattr(self, "_job", None) is not None:
            self._job.cancel()
            self._job = None
        if new_status == Status.INVALID and self._cycle is not None and self._cycle.status == "running":
            self._cycle.status, self._cycle.end = "stopped", self.context.now()
