"""The ``dfs_astar`` planning plugin: the paper's excavation path generation (section VI-A).

One call plans one dig cycle in one excavation plane:

1. sample the plane's current, target and threshold lines (:mod:`.excavation_plane`);
2. select the profile (:mod:`.profile_selection`): nothing to dig, tip grading or
   normal digging with its point of attack;
3. plan phase 2, the cut: DFS on the cylinder lattice (:mod:`.normal_digging`) or the
   constant-angle pass along the target (:mod:`.tip_grading`);
4. plan phases 1, 3, 4, 5 with A* on the 4D lattice (:mod:`.astar`) against the map —
   phase 1 against the current map (through a hover pose above the point of attack),
   phases 3-5 against the map with the planned cut applied, 3 and 4 without spilling;
5. allocate time to every phase at the actuators' reference velocities, within the
   pump's flow and the engine's power (:mod:`.time_allocation`).

The caller may force the profile (``kind``: the task tree decides between normal digging
and tip grading) and confine the cycle to a region of the site (``region``: the base
location's share of the ROI; outside it the ground counts as done). The collision field
takes the ground under the crawler (plus ``footprint_margin``) as the ground the machine
stands on, so that map cells of the machine itself never block its own plans.

The dump site is a :class:`~earthcut.model.dump_area.DumpArea` (or, for callers that have one,
a point): the load goes to the lowest place of the area that takes it (:mod:`.dump_area`),
released above the pile as the map sees it; a full area is ``DUMP_AREA_FULL``.

Failures come back as an :class:`~.results.Outcome` with a sentence, never as an
exception, so the behaviour tree can move the base, stop digging or report.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from earthcut.model.dump_area import DumpArea, can_dump_over
from earthcut.model.frames import BasePose, wrap_angle
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory
from earthcut.model.units import BAR

from .arm import ArmModel
from .astar import AStarResult, LatticeAStar
from .base import PlanningPlugin, TargetLike
from .collision import CollisionField, clear_footprint, filled_heights
from .config import PlannerConfig
from .dump_area import full_message, landings, release_height
from .excavation_plane import ExcavationPlane, Region, height_function, known_heights, sample_plane, target_plane
from .normal_digging import ProfileAttempt, attack_poses, make_search, plan_normal_digging
from .profile_selection import fallback_attacks, lowered, select_profile, work_mask
from .results import PHASES, CyclePlan, DiggingProfile, DumpLanding, Outcome, PhasePath, ProfileKind, Selection
from .swept_volume import apply_cut
from .time_allocation import PumpLimits, acceleration_limits, allocate, with_ramps
from .tip_grading import UNREACHABLE_REST, plan_tip_grading
from .waypoints import dump_poses, empties, hover_pose, lift_pose, transit_pose
from .zone_swing import choose_swing, path_blocker, swing_blocker

FloatArray = NDArray[np.float64]

#: swing step of the planes :meth:`ExcavationPlanner.finishable` checks points in [rad]
FINISH_STEP = np.radians(0.5)


def _finite(values: ArrayLike) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))


def input_problem(current: HeightMap, base: BasePose, swing: float,
                  dump_site: DumpArea | Sequence[float]) -> str | None:
    """What is malformed or not finite among :meth:`ExcavationPlanner.plan_cycle`'s arguments, or None.

    Checked before any work so that garbage in is answered with ``INVALID_INPUT`` and a sentence, never
    an exception from deep inside (a NaN dump site once indexed the collision grid with a huge integer).
    NaN heights in the map are allowed: they are cells never observed.
    """
    try:
        if not _finite(swing) or np.ndim(swing) != 0:
            return f"swing {swing!r} is not a finite angle"
        pose = (base.x, base.y, base.z, base.yaw, base.roll, base.pitch)
        if not _finite(pose):
            return f"base pose {tuple(round(float(v), 3) for v in pose)} is not finite"
        heights = np.asarray(current.heights, dtype=float)
        if heights.shape != tuple(current.grid.shape):
            return f"map heights of shape {heights.shape} on a grid of shape {tuple(current.grid.shape)}"
        if np.isinf(heights).any():
            return "the map has infinite heights"
        if isinstance(dump_site, DumpArea):
            outline = np.asarray(dump_site.outline, dtype=float)
            if outline.ndim != 2 or outline.shape[1] != 2 or len(outline) < 3 or not _finite(outline):
                return f"dump area outline of shape {outline.shape} is not 3 or more finite (x, y) vertices"
            if not _finite((dump_site.release_height, dump_site.max_pile_height)):
                return "the dump area's release height or pile limit is not finite"
            floor = dump_site.floor
            if not isinstance(floor, HeightMap) and not _finite(floor):
                return f"the dump area's floor {floor!r} is not finite"
            return None
        point = np.asarray(dump_site, dtype=float)
        if point.ndim != 1 or len(point) not in (2, 3) or not _finite(point):
            return f"dump site {np.round(point, 3).tolist()} is not a finite (x, y) or (x, y, z) point"
    except (TypeError, ValueError, AttributeError) as why:  # not even the right kind of object
        return f"malformed argument: {type(why).__name__}: {why}"
    return None


def best_volume(attempt: ProfileAttempt | None) -> float:
    """The volume of an attempt's cut, 0 for none."""
    return 0.0 if attempt is None or attempt.profile is None else float(attempt.profile.volume)


class ExcavationPlanner(PlanningPlugin):
    """Normal digging by DFS, tip grading along the target, A* for the other phases."""

    name = "dfs_astar"
    Config = PlannerConfig

    def __init__(self, machine: Machine, config: PlannerConfig | None = None):
        super().__init__(machine, config)
        self.config: PlannerConfig
        self.arm = ArmModel(machine)
        self.reach = machine.reach_table  # farthest tip radius against height, shared with the mission checks
        c = self.config
        self.astar = LatticeAStar(self.arm, c.astar_step, time_weight=c.time_weight, funnel_rate=c.funnel_rate,
                                  spill_margin=c.spill_margin, shortcut=c.shortcut)
        self.r_near = c.r_min if c.r_min is not None else machine.spec.undercarriage.length / 2.0 + 1.0
        # what the actuators can change their speed by: the swing's acceleration limit (deg/s^2 in the file);
        hyd = machine.hydraulics
        self.acceleration = acceleration_limits(np.radians(machine.spec.swing.max_acceleration), hyd.velocity_max,
                                                hyd.time_constant)

    # ------------------------------------------------------------------ building blocks

    def excavation_plane(self, current: HeightMap, target: TargetLike, base: BasePose, swing: float,
                         known: FloatArray | None = None, region: Region | None = None) -> ExcavationPlane:
        """Current, target and threshold lines of the plane at ``swing`` (``known``: the map's heights with
        unobserved cells NaN, if already at hand; ``region``: where soil may be removed)."""
        c = self.config
        return sample_plane(current, height_function(target), base, swing, self.arm.width, c.grading_threshold,
                            c.plane_step, c.plane_length, c.lateral_samples, self.machine.spec.arm_offset, known,
                            region, c.region_batter)

    def select(self, plane: ExcavationPlane, previous: ProfileKind | None = None, kind: ProfileKind | None = None,
               min_volume: float | None = None) -> Selection:
        """Profile selection in a plane (see :mod:`.profile_selection`); ``kind`` forces the profile."""
        can_attack = lambda point: bool(attack_poses(self.arm, plane, self.config, point, plane.swing))  # noqa: E731
        return select_profile(plane, self.reach, self.config, self.r_near, self.machine.bucket_capacity,
                              self.arm.width, previous, self.arm, can_attack, force=kind, min_volume=min_volume)

    def select_forced(self, plane: ExcavationPlane, previous: ProfileKind | None,
                      kind: ProfileKind | None) -> tuple[ExcavationPlane, Selection]:
        """:meth:`select`; forced normal digging on ground the planner's threshold leaves to tip grading
        attacks any soil above ``done_tolerance`` instead (the plane with its threshold lowered so)."""
        selection = self.select(plane, previous, kind)
        low = self.config.done_tolerance
        if kind == ProfileKind.NORMAL and selection.outcome == Outcome.NO_FEASIBLE_PROFILE \
                and self.config.grading_threshold > low:
            plane = lowered(plane, low)
            selection = self.select(plane, None, kind, min_volume=0.0)
        return plane, selection

    def plan_profile(self, plane: ExcavationPlane, selection: Selection) -> ProfileAttempt:
        """Phase 2 for a selection whose outcome is OK.

        When normal digging finds no cut at the point of attack (close to the machine the
        bucket cannot take a penetrating pose), a tip-grading pass is planned instead: it
        takes the soil down to the target along the line until the bucket is full.
        """
        def grading() -> ProfileAttempt:
            if not np.isfinite(selection.grade_near):
                return ProfileAttempt(None, UNREACHABLE_REST)
            return plan_tip_grading(self.arm, plane, self.config, make_search(self.arm, plane, self.config),
                                    selection.grade_near, selection.grade_far)

        if selection.kind == ProfileKind.NORMAL:
            assert selection.attack is not None
            attempt = self.stretch_cut(plane, selection.attacks or (selection.attack,), selection.r_near)
            if attempt.profile is None:
                fallback = grading()
                if fallback.profile is not None:
                    return ProfileAttempt(fallback.profile, f"normal digging found no cut ({attempt.reason}); "
                                                            f"tip grading instead")
            elif attempt.profile.volume < self.config.sliver_volume * self.machine.bucket_capacity:
                # a sliver (soil the cut cannot get under, beyond the share's edge): a cycle spent on a few
                # litres; a grading pass along the target takes more of what is left
                fallback = grading()
                if fallback.profile is not None and fallback.profile.volume > attempt.profile.volume:
                    return ProfileAttempt(fallback.profile, f"normal digging found only a "
                                                            f"{attempt.profile.volume:.2f} m^3 cut; tip grading "
                                                            f"({fallback.profile.volume:.2f} m^3) instead")
            return attempt
        return grading()

    def finishable(self, target: TargetLike, base: BasePose, points: ArrayLike) -> NDArray[np.bool_]:
        """Per site point: a tip-grading pose stands on the target there from ``base`` (the grading interval's test,
        :func:`.profile_selection.work_mask`, in the plane through the point, every ``FINISH_STEP`` of swing).

        All the planes at once, as one stack, and only at the bins that hold a point: the answer of a call per
        plane over all its bins, for a fraction of the time (``earthcut validate`` asks it per base location).
        """
        c = self.config
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        d = points - np.array([base.x, base.y])
        radius = np.hypot(d[:, 0], d[:, 1])
        swing = np.round(wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - base.yaw) / FINISH_STEP) * FINISH_STEP
        values, which = np.unique(swing, return_inverse=True)
        planes = target_plane(height_function(target), base, values, self.arm.width, c.grading_threshold,
                              c.plane_step, c.plane_length, c.lateral_samples, self.machine.spec.arm_offset)
        bins = planes.bin_of(radius)
        asked = np.zeros(np.shape(planes.target), dtype=bool)
        asked[which, bins] = True
        mask = work_mask(planes, self.reach, self.r_near, c.r_max, c.reach_margin, self.arm, c.grading_angles,
                         (c.grading_threshold, c.entry_angle), c.grading_offset, c.toe_rounding, only=asked)
        return mask[which, bins] & (radius <= planes.r[-1])

    def stretch_cut(self, plane: ExcavationPlane, attacks: Sequence[tuple[float, float]],
                    r_near: float) -> ProfileAttempt:
        """The normal-digging cut of the farthest stretch that gives one worth a cycle (:meth:`normal_cut` at each
        point of attack, farthest first): the first that takes at least a sliver, else the largest. A stretch
        whose cut is none or a sliver (below ``sliver_volume`` of a bucketful: at the edge of the workspace, beyond
        the share's edge) gives way to the next."""
        sliver = self.config.sliver_volume * self.machine.bucket_capacity
        best: ProfileAttempt | None = None
        for i, attack in enumerate(attacks):
            attempt = self.normal_cut(plane, attack, r_near)
            if i > 0 and attempt.profile is not None:
                attempt = ProfileAttempt(attempt.profile, f"stretch at r = {attack[0]:.2f} m: the farther ones "
                                                          f"(from {attacks[0][0]:.2f} m) give {best_volume(best):.2f} "
                                                          f"m^3 at most"
                                                          + (f" ({attempt.reason})" if attempt.reason != "ok" else ""))
            if attempt.profile is not None and attempt.profile.volume >= sliver:
                return attempt
            if best is None or (attempt.profile is not None
                                and (best.profile is None or attempt.profile.volume > best.profile.volume)):
                best = attempt
        assert best is not None
        return best

    def normal_cut(self, plane: ExcavationPlane, attack: tuple[float, float], r_near: float) -> ProfileAttempt:
        """A normal-digging cut from the point of attack or, when none there fills the band, from nearer the cabin.

        Down a face rising away from the machine, or at the edge of the workspace, the bucket
        cannot always start a full cut at the far end of the stretch (it gets no cut, or only a
        sliver); the points of :func:`.profile_selection.fallback_attacks` are tried then, and the
        first cut in the band wins, else the largest valid one.
        """
        c = self.config
        first = plan_normal_digging(self.arm, plane, c, attack, r_near)
        best = first
        for point in fallback_attacks(plane, attack, r_near):
            if best.profile is not None and best.profile.in_band:
                break
            retry = plan_normal_digging(self.arm, plane, c, point, r_near)
            if retry.profile is not None and (best.profile is None or retry.profile.in_band
                                              or retry.profile.volume > best.profile.volume):
                best = ProfileAttempt(retry.profile, f"attacked at r = {point[0]:.2f} m instead of "
                                                     f"{attack[0]:.2f} m ({first.reason})")
        return best

    def collision_field(self, heights: FloatArray, grid: GridSpec, base: BasePose, swing0: float) -> CollisionField:
        """The clearance field of filled ``heights`` on ``grid``, on the A* swing lattice anchored at ``swing0``."""
        return CollisionField(grid, heights, base, self.arm, swing0, self.config.astar_step[0],
                              r_max=self.config.plane_length + 0.5)

    def plan_phase(self, start: ArrayLike, goal: ArrayLike, field: CollisionField, *, spill: bool,
                   anchor: str = "start") -> AStarResult:
        """A* between two configurations (the field anchored at the anchor endpoint's swing)."""
        c = self.config
        return self.astar.plan(start, goal, field, clearance=c.clearance, spill=spill, anchor=anchor,
                               budget=c.astar_budget, swing_pad=c.swing_pad)

    # ------------------------------------------------------------------ one dig cycle

    def plan_cycle(self, current: HeightMap, target: TargetLike, base: BasePose, swing: float,
                   start_q: ArrayLike, dump_site: DumpArea | Sequence[float],
                   previous: ProfileKind | None = None, *, kind: ProfileKind | None = None,
                   region: Region | None = None) -> CyclePlan:
        """Five phase trajectories of one dig cycle, or the outcome that says why not.

        ``dump_site``: the dump area (the load's landing point is chosen in it, ``plan.landing``), or a
        site point ``(x, y)`` / ``(x, y, z)`` every load is dumped at. ``kind`` forces the profile (None: the
        planner selects it); ``region`` says where the cycle may remove soil, ``region(x, y) -> bool`` on site
        arrays (None: everywhere). ``plan.kind`` is the profile actually planned (normal digging that finds no
        cut near the machine grades instead).
        """
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        problem = input_problem(current, base, swing, dump_site)
        if problem is not None:
            return CyclePlan(Outcome.INVALID_INPUT, problem)
        start_q = np.asarray(start_q, dtype=float)
        swing = float(wrap_angle(swing))
        kin = self.machine.kinematics
        if start_q.shape != (4,) or not np.all(np.isfinite(start_q)):
            return CyclePlan(Outcome.INVALID_START, f"start configuration {np.round(start_q, 3).tolist()} is not "
                                                    f"4 finite values")
        if not kin.within_strokes(start_q, -1e-6):
            return CyclePlan(Outcome.INVALID_START, f"start configuration {np.round(start_q, 3)} is outside the "
                                                    f"strokes")
        known = known_heights(current)
        plane = self.excavation_plane(current, target, base, swing, known, region)
        plane, selection = self.select_forced(plane, previous, kind)
        if selection.outcome != Outcome.OK:
            timings["profile_ms"] = (time.perf_counter() - t0) * 1e3
            return CyclePlan(selection.outcome, selection.message, selection=selection, timings_ms=timings,
                             plane=plane)
        attempt = self.plan_profile(plane, selection)
        timings["profile_ms"] = (time.perf_counter() - t0) * 1e3
        profile = attempt.profile
        if profile is None and attempt.reason == UNREACHABLE_REST:
            return CyclePlan(Outcome.NOTHING_TO_DIG, f"{selection.message}; {attempt.reason}", selection=selection,
                             timings_ms=timings, plane=plane)
        if profile is None:
            return CyclePlan(Outcome.NO_FEASIBLE_PROFILE, f"{selection.kind.value}: {attempt.reason}",
                             kind=selection.kind, selection=selection, timings_ms=timings, plane=plane)
        plan = self.plan_phases(current, known, plane, profile, base, start_q, dump_site, timings)
        if isinstance(plan, CyclePlan):
            return CyclePlan(plan.outcome, plan.message, kind=profile.kind, selection=selection, profile=profile,
                             paths=plan.paths, timings_ms=timings, plane=plane)
        paths, landing = plan
        knots = [paths[0].q, profile.q, paths[1].q, paths[2].q, paths[3].q]
        keep_out = dump_site.keep_out if isinstance(dump_site, DumpArea) else ()
        for i, (name, q) in enumerate(zip(PHASES, knots)):  # every shape on the way, not only the swing's ends
            blocked = path_blocker(self.machine, keep_out, base, q)
            if blocked is not None:
                return CyclePlan(Outcome.NO_COLLISION_FREE_PATH, f"phase {i + 1} ({name}): the planned path passes "
                                                                 f"the arm over or near zone '{blocked[0]}' (at knot "
                                                                 f"{blocked[1] + 1} of {len(q)})", kind=profile.kind,
                                 selection=selection, profile=profile, paths=tuple(paths), timings_ms=timings,
                                 plane=plane)
        phases = tuple(self.allocate(q, i, f"phase {i + 1}: {name}") for i, (name, q) in enumerate(zip(PHASES, knots)))
        timings["total_ms"] = (time.perf_counter() - t0) * 1e3
        note = "" if profile.in_band else f" (volume {profile.volume:.2f} m^3 outside the band of the aim)"
        if attempt.reason.startswith("attacked at") or profile.kind != selection.kind:
            note += f"; {attempt.reason}"  # where the cut started instead, or why the profile changed
        return CyclePlan(Outcome.OK, f"{selection.message}; expected {profile.volume:.2f} m^3{note}",
                         kind=profile.kind, selection=selection, profile=profile, phases=phases, paths=tuple(paths),
                         expected_volume=profile.volume, timings_ms=timings, plane=plane, landing=landing)

    def allocate(self, q: ArrayLike, phase: int, label: str = "") -> Trajectory:
        """Time allocation of phase ``phase`` (0-4) through knots ``q``: reference velocities, ``pump_margin``
        of the pump flow and of the hydraulic power at the phase's nominal pressure, with speed ramps from and to
        rest within the actuators' accelerations (:func:`.time_allocation.with_ramps`)."""
        hydraulics, c = self.machine.hydraulics, self.config
        pump = PumpLimits(hydraulics, c.phase_pressure[phase] * BAR, c.pump_margin)
        trajectory = allocate(q, hydraulics.reference_velocity, label, pump=pump)
        if not c.acceleration_ramps:
            return trajectory
        # the cut's knots are dense (the DFS lattice) and indexed by its grading slice: retimed, none added
        return with_ramps(trajectory, self.acceleration, add_knots=PHASES[phase] != "cut")

    def plan_phases(self, current: HeightMap, known: FloatArray, plane: ExcavationPlane, profile: DiggingProfile,
                    base: BasePose, start_q: FloatArray, dump_site: DumpArea | Sequence[float],
                    timings: dict[str, float]) -> tuple[list[PhasePath], DumpLanding | None] | CyclePlan:
        """A* for phases 1, 3, 4, 5 around a planned cut (and, for a dump area, where the load lands)."""
        c = self.config
        filled = filled_heights(HeightMap(current.grid, known), c.unknown_margin)
        if filled is None:
            return CyclePlan(Outcome.MAP_UNKNOWN, "the elevation map has no observed cell")
        grid = current.grid
        under = self.machine.spec.undercarriage
        filled = clear_footprint(filled, grid, base, under.length, under.width, c.footprint_margin)
        cut = apply_cut(HeightMap(grid, filled), plane, profile.envelope, self.arm.width).heights
        swing = plane.swing
        paths: list[PhasePath] = []

        def run(name: str, start: FloatArray, goal: FloatArray, field: CollisionField, spill: bool,
                anchor: str) -> PhasePath | CyclePlan:
            t = time.perf_counter()
            result = self.plan_phase(start, goal, field, spill=spill, anchor=anchor)
            timings[f"{name}_ms"] = (time.perf_counter() - t) * 1e3
            if result.q is None:
                return CyclePlan(Outcome.NO_COLLISION_FREE_PATH, f"phase {PHASES.index(name) + 1} ({name}): "
                                                                 f"{result.reason}", paths=tuple(paths))
            path = PhasePath(name, result.q, result.expansions, result.flow)
            paths.append(path)
            return path

        keep_out = dump_site.keep_out if isinstance(dump_site, DumpArea) else ()
        blocker = swing_blocker(self.machine, keep_out, base, start_q, profile.q[0])
        if blocker is not None:
            return CyclePlan(Outcome.NO_COLLISION_FREE_PATH, f"phase 1 (approach): the swing from the start to the cut "
                                                             f"passes the arm over or near zone '{blocker}'")
        before = self.collision_field(filled, grid, base, swing)
        # swing high, then come down onto the point of attack from above: A* leg by leg
        hover = hover_pose(self.arm, before, profile.q[0], margin=c.clearance)
        transit = transit_pose(self.arm, before, start_q, swing, c.clearance)
        stops = [start_q] + [w for w in (transit, hover) if w is not None] + [profile.q[0]]
        t = time.perf_counter()
        legs = []
        for a, b in zip(stops[:-1], stops[1:]):
            legs.append(self.plan_phase(a, b, before, spill=False, anchor="goal"))
            if legs[-1].q is None:
                break
        timings["approach_ms"] = (time.perf_counter() - t) * 1e3
        if legs[-1].q is None:
            return CyclePlan(Outcome.NO_COLLISION_FREE_PATH, f"phase 1 (approach): {legs[-1].reason}",
                             paths=tuple(paths))
        q = np.concatenate([legs[0].q] + [leg.q[1:] for leg in legs[1:]])
        paths.append(PhasePath("approach", q, sum(leg.expansions for leg in legs), sum(leg.flow for leg in legs)))
        after = before.with_heights(cut)  # the columns the cut does not reach are the same as before
        fill = profile.volume * c.swell / self.machine.bucket_capacity
        landing: DumpLanding | None = None
        if isinstance(dump_site, DumpArea):
            t = time.perf_counter()
            found = self.dump_goals(after, base, dump_site, profile.volume, fill, start=profile.q[-1])
            timings["dump_area_ms"] = (time.perf_counter() - t) * 1e3
            if isinstance(found, CyclePlan):
                return CyclePlan(found.outcome, found.message, paths=tuple(paths))
            goals, landing = found
        else:
            goals = dump_poses(self.arm, after, base, dump_site, c.dump_clearance, c.clearance, fill=fill)
            if goals is None:
                return CyclePlan(Outcome.DUMP_UNREACHABLE, f"no carry and dump pose over the dump site "
                                                           f"{tuple(round(float(v), 2) for v in dump_site)}",
                                 paths=tuple(paths))
        carry, dump = goals
        lifted = lift_pose(self.arm, after, profile.q[-1], float(carry[0]), c.lift_clearance, c.clearance,
                           carry=carry, spill_margin=c.spill_margin, step=np.asarray(c.astar_step))
        if lifted is None:
            return CyclePlan(Outcome.NO_COLLISION_FREE_PATH, "phase 3 (lift): no lifted pose clears the ground",
                             paths=tuple(paths))
        for name, a, b, field, spill in (("lift", profile.q[-1], lifted, after, True),
                                         ("convey", lifted, carry, after, True)):
            step = run(name, a, b, field, spill, "start")
            if isinstance(step, CyclePlan):
                return step
        at_dump = self.collision_field(cut, grid, base, float(carry[0]))
        last = run("dump", carry, dump, at_dump, spill=False, anchor="start")
        if isinstance(last, CyclePlan):
            return last
        return paths, landing

    def dump_goals(self, field: CollisionField, base: BasePose, area: DumpArea, volume: float,
                   fill: float, start: FloatArray | None = None) -> tuple[tuple[FloatArray, FloatArray], DumpLanding] \
            | CyclePlan:
        """Carry and dump poses over the best place of the dump area that takes a load of ``volume`` (bank m^3)
        on the map ``field`` holds (:mod:`.dump_area`), trying the ``dump_tries`` best for a pose.

        With the area's ``keep_out`` zones and the cut's end configuration ``start``, a place is taken only if the
        swing from ``start`` to its carry pose passes the arm over no zone one way or the other (:mod:`.zone_swing`:
        the carry and dump poses then a turn on where the other way is the clear one)."""
        c = self.config
        load = min(volume, self.machine.bucket_capacity / c.swell)  # the rest is pushed ahead of the edge
        found = landings(area, field.grid, field.heights, base, load, float(np.tan(c.dump_repose)), self.arm.width,
                         self.machine.spec.upper.tail_swing_radius, c.dump_spacing, c.dump_cell)
        if not len(found):
            return CyclePlan(Outcome.DUMP_AREA_FULL, full_message(area, found, load))
        # where the bucket can be held over the place at the release height (the carry poses' reach)
        x, y = found.points[:, 0], found.points[:, 1]
        edge = np.maximum(area.floor_at(x, y) + area.release_height, found.pile_top + area.clearance)
        reachable = can_dump_over(self.machine.kinematics, np.hypot(x - base.x, y - base.y), edge - base.z)
        if not reachable.any():
            return CyclePlan(Outcome.DUMP_UNREACHABLE, f"none of the {len(found)} places of the dump area that take "
                                                       f"the load is within reach of this base location")
        places = np.flatnonzero(reachable)[: c.dump_tries]
        # the first place whose dump pose empties the bucket; else the first with any (a part load it does not
        # let go of is carried into the next cycle and spills where the bucket next tilts, on the work)
        holding_on = None
        blockers: list[str] = []
        for point, height, top in zip(found.points[places], found.pile_height[places], found.pile_top[places]):
            edge = release_height(area, field.grid, field.heights, point, float(top))
            goals = dump_poses(self.arm, field, base, point, c.dump_clearance, c.clearance, fill=fill, edge_z=edge,
                               offsets=c.dump_offsets)
            if goals is None:
                continue
            if area.keep_out and start is not None:
                swing, blocker = choose_swing(self.machine, area.keep_out, base, start, goals[0])
                if swing is None:
                    blockers.append(str(blocker))
                    continue
                shift = swing - float(goals[0][0])
                goals = (goals[0] + np.array([shift, 0, 0, 0]), goals[1] + np.array([shift, 0, 0, 0]))
            landing = DumpLanding(float(point[0]), float(point[1]), edge, float(height), load)
            if empties(self.arm, goals[1]):
                return goals, landing
            holding_on = holding_on or (goals, landing)
        if holding_on is not None:
            return holding_on
        if blockers:
            names = ", ".join(sorted({f"'{name}'" for name in blockers}))
            return CyclePlan(Outcome.DUMP_UNREACHABLE, f"every swing from the cut to the {len(blockers)} places of "
                                                       f"the dump area with a dump pose passes the arm over exclusion "
                                                       f"zone {names}, either way round")
        return CyclePlan(Outcome.DUMP_UNREACHABLE, f"no carry and dump pose over the {len(places)} lowest places of "
                                                   f"the dump area round ({area.centre[0]:.2f}, "
                                                   f"{area.centre[1]:.2f}) that take the load ({len(found)} do)")
