"""The planner in the end-to-end dig cycle: forced profiles, the cycle's region, the dump pose (checked in
the simulator), pump-aware time allocation (a hand calculation) and the machine's own footprint in the map."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dump_replay import replay_dump

from earthcut.backends.base import SiteSetup
from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.executive.mission.loader import base_poses
from earthcut.executive.mission.schema import Mission
from earthcut.model import BasePose, GridSpec
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import PlaneTerrain, rasterize
from earthcut.model.yamlfile import read_yaml, validate
from earthcut.plugins.planning import Outcome, ProfileKind
from earthcut.plugins.planning.collision import clear_footprint
from earthcut.plugins.planning.config import PlannerConfig
from earthcut.plugins.planning.planner import ExcavationPlanner
from earthcut.plugins.planning.time_allocation import PumpLimits, allocate
from test_planning_checker import Case, Cut, HeightMapTerrain, check_plan, dense

GRID = GridSpec.covering((-8.0, 14.0), (-9.0, 9.0), 0.1)
QUICK = Path(__file__).resolve().parents[1] / "missions" / "quick.yaml"


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def start_pose(machine, dump) -> np.ndarray:
    return machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), float(np.arctan2(dump[1], dump[0])))


def flat_case(depth: float, dump=(0.0, 6.5)) -> Case:
    return Case(f"flat{depth}", PlaneTerrain(kind="plane", height=0.0), PlaneTerrain(kind="plane", height=-depth),
                BasePose(), 0.0, dump, "flat", GRID)


# ---------------------------------------------------------------------- 1. the tree decides the profile


def test_forced_normal_digging_where_the_planner_would_grade(machine):
    """40 cm of soil under a 50 cm threshold: the planner grades; forced, it digs normally (and the cycle is
    valid by the independent checker)."""
    planner = ExcavationPlanner(machine, PlannerConfig(grading_threshold=0.5))
    case = flat_case(0.4)
    args = (case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump), case.dump)
    assert planner.plan_cycle(*args).kind == ProfileKind.TIP_GRADING
    plan = planner.plan_cycle(*args, kind=ProfileKind.NORMAL)
    assert plan.ok and plan.kind == ProfileKind.NORMAL, plan.message
    report = check_plan(machine, case, plan)
    assert report.ok, report.problems
    assert report.volume > 0.3


def test_forced_normal_digging_ignores_the_hysteresis(machine, planner):
    case = flat_case(0.3)  # 5 cm above the 25 cm threshold: within the hysteresis after a grading pass
    args = (case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump), case.dump)
    assert planner.plan_cycle(*args, previous=ProfileKind.TIP_GRADING).kind == ProfileKind.TIP_GRADING
    plan = planner.plan_cycle(*args, previous=ProfileKind.TIP_GRADING, kind=ProfileKind.NORMAL)
    assert plan.ok and plan.kind == ProfileKind.NORMAL, plan.message


def test_forced_tip_grading_where_the_planner_would_dig(machine, planner):
    case = flat_case(0.5)
    args = (case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump), case.dump)
    assert planner.plan_cycle(*args).kind == ProfileKind.NORMAL
    plan = planner.plan_cycle(*args, kind=ProfileKind.TIP_GRADING)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    report = check_plan(machine, case, plan)  # the tip follows the target within 3 cm along the pass
    assert report.ok, report.problems


def test_forced_normal_digging_that_falls_back_to_grading_says_so(machine, planner):
    """7 cm of soil, 2 cm above the floor normal digging keeps to: no normal cut exists, the fallback grades,
    and ``kind`` tells."""
    case = flat_case(0.07)
    plan = planner.plan_cycle(case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump),
                              case.dump, kind=ProfileKind.NORMAL)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING and plan.profile.kind == ProfileKind.TIP_GRADING
    assert "tip grading instead" in plan.message


@pytest.mark.parametrize("soil", [0.08, 0.10])
def test_forced_normal_digging_that_finds_only_a_sliver_grades_instead(machine, soil):
    """8-10 cm of soil over level ground: the one normal cut there is takes 0.04-0.12 m^3 (a cycle for a few
    litres); a grading pass along the target takes a bucketful, so the plan grades and says why."""
    case = flat_case(soil)
    args = (case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump), case.dump)
    sliver = ExcavationPlanner(machine, PlannerConfig(sliver_volume=0.0)).plan_cycle(*args, kind=ProfileKind.NORMAL)
    assert sliver.ok and sliver.kind == ProfileKind.NORMAL and sliver.expected_volume < 0.13
    plan = ExcavationPlanner(machine, PlannerConfig()).plan_cycle(*args, kind=ProfileKind.NORMAL)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    assert plan.expected_volume > 3 * sliver.expected_volume and "tip grading" in plan.message
    assert check_plan(machine, case, plan).ok


@pytest.mark.parametrize("kind", [ProfileKind.NORMAL, ProfileKind.TIP_GRADING])
def test_forced_profile_on_finished_ground_has_nothing_to_dig(machine, planner, kind):
    case = flat_case(0.02)
    plan = planner.plan_cycle(case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump),
                              case.dump, kind=kind)
    assert plan.outcome == Outcome.NOTHING_TO_DIG, plan.message


def test_forced_tip_grading_where_no_pass_can_be_planned_is_no_feasible_profile(machine, planner):
    case = flat_case(1.4)  # 1.4 m of soil: no constant-angle pass along the target
    plan = planner.plan_cycle(case.height_map(), case.target, case.base, case.swing, start_pose(machine, case.dump),
                              case.dump, kind=ProfileKind.TIP_GRADING)
    assert plan.outcome == Outcome.NO_FEASIBLE_PROFILE and not plan.phases, plan.message


# ---------------------------------------------------------------------- 2. the cycle's region


def test_quick_mission_cycles_stay_in_the_roi(machine, planner):
    """quick.yaml: a 10 deg rise cut to level ground over a 2 m x 2 m ROI (x 6..8, y -1..1). Without a region
    every cycle attacks at the far end of the rise (10.7 m); with it the attack and the lowered ground (from
    the planned cutting-edge trace, the checker's model) lie in the ROI, cycle after cycle."""
    spec = validate(Mission, read_yaml(QUICK))
    grid = GridSpec.covering(tuple(spec.site.area.x), tuple(spec.site.area.y), spec.site.cell)
    ground = rasterize(spec.site.ground, grid)
    base, dump, target = base_poses(spec)[0], (spec.dump_site.x, spec.dump_site.y), spec.target
    xs, ys = grid.centres()

    def roi(x, y):
        return (np.abs(x - 7.0) <= 1.0) & (np.abs(y) <= 1.0)

    q = start_pose(machine, dump)
    unconfined = planner.plan_cycle(HeightMap(grid, ground), target, base, 0.0, q, dump)
    assert unconfined.ok and unconfined.selection.attack[0] > 10.0
    previous, removed = None, 0.0
    for cycle in range(6):
        plan = planner.plan_cycle(HeightMap(grid, ground), target, base, 0.0, q, dump, previous=previous, region=roi)
        if not plan.ok:
            break
        case = Case("quick", HeightMapTerrain(grid, ground), target, base, 0.0, dump, "roi", grid)
        case.start_q = lambda machine, q=q: q  # type: ignore[method-assign]
        report = check_plan(machine, case, plan)
        # every constraint holds; a grading pass follows the region's target (done outside, battered up to
        # that ground at the far edge) rather than the mission's level one, which the checker compares with
        assert set(report.problems) <= {"grading"}, (cycle, report.problems)
        if plan.kind == ProfileKind.NORMAL:
            assert 6.0 <= plan.selection.attack[0] <= 8.0
        tips = machine.kinematics.planar(dense(plan.phase("cut"), 0.02)).tip
        after = Cut(machine, base, 0.0, tips).ground(HeightMapTerrain(grid, ground),
                                                     np.stack([xs, ys, ground], axis=-1))
        lowered = ground - after > 0.01
        assert lowered.any() or cycle > 0
        assert roi(xs[lowered], ys[lowered]).all(), (cycle, xs[lowered].max(), xs[lowered].min())
        removed += float((ground - after).sum() * grid.cell**2)
        ground, previous, q = after, plan.kind, plan.phases[-1].q[-1]
    assert cycle >= 1 and plan.outcome == Outcome.NOTHING_TO_DIG, plan.message
    assert removed > 0.4  # the lane's share of the ROI's soil, less the batter at its far edge


# ---------------------------------------------------------------------- 3. the dump pose, in the simulator


PART_LOAD_XFAIL = pytest.mark.xfail(
    reason="a part load pours only once the bucket tilts past ~125 deg; no carry pose within 0.25 m of the planned "
           "release tilts the opened bucket that far, so the one chosen lands ~0.6 m beyond the site", strict=True)


@pytest.mark.parametrize("dump, mound_height", [((2.0, -5.0), 0.6), ((-3.0, 5.0), 0.6),
                                                pytest.param((2.0, -5.0), 0.25, marks=PART_LOAD_XFAIL)])
def test_dumped_soil_lands_on_the_dump_site(machine, planner, dump, mound_height):
    """The planned convey and dump phases executed on the simulator (the arm put at each 50 ms sample): the
    soil the bucket lets go — the load the plan expects, a full one or a part load that pours only late in
    the opening — lands with its centroid within 0.5 m of the dump site, and none stays in."""
    site = scenarios.flat_site(x_range=(-8.0, 12.0), y_range=(-9.0, 9.0), cell=0.1, dump_site=(*dump, 0.0))
    xs, ys = site.grid.centres()
    mound = site.initial_heights + np.clip(mound_height - 0.3 * np.hypot(xs - 7.5, ys), 0.0, None)
    site = SiteSetup(grid=site.grid, initial_heights=mound, start=site.start, dump_site=site.dump_site)
    plan = planner.plan_cycle(HeightMap(site.grid, mound), PlaneTerrain(kind="plane", height=0.0), BasePose(), 0.0,
                              start_pose(machine, dump), dump)
    assert plan.ok, plan.message
    sim = SimBackend(machine, site, scenarios.quiet(), seed=0)
    sim.start()
    load = min(plan.expected_volume, sim.soil.capacity)
    gain, gx, gy = replay_dump(sim, plan, load)
    assert sim.soil.bucket < 0.02 * sim.soil.capacity and sim.soil.air_volume() == 0.0
    assert gain.sum() * sim.terrain.grid.cell**2 == pytest.approx(load, rel=0.02)
    centroid = np.array([(gx * gain).sum(), (gy * gain).sum()]) / gain.sum()
    assert np.hypot(*(centroid - np.array(dump))) < 0.5, centroid


# ---------------------------------------------------------------------- 4. time allocation within the pump


def test_time_allocation_keeps_pump_flow_and_engine_power(machine):
    """Boom and stick extend together, each 1 s at its reference speed: by hand (areas from the bores), the
    pumps at 90 % need 1.26 s for the oil, the engine at 90 % 1.57 s at 250 bar; at 100 bar the flow binds."""
    spec = machine.spec
    assert (spec.cylinders.boom.count, spec.cylinders.boom.bore_mm, spec.cylinders.stick.bore_mm) == (2, 145, 165)
    assert (spec.hydraulics.pumps, spec.hydraulics.pump_flow_lpm, spec.hydraulics.engine_power_kw,
            spec.hydraulics.efficiency) == (2, 250, 196, 0.85)
    oil = 0.15 * 2 * math.pi * 0.145**2 / 4 + 0.21 * math.pi * 0.165**2 / 4  # m^3: 0.009444
    pump = 2 * 250 / 60000.0  # m^3/s
    power = 0.85 * 196e3  # W
    q = np.array([[0.0, 3.0, 4.0, 2.5], [0.0, 3.15, 4.21, 2.5]])
    v_ref = machine.hydraulics.reference_velocity
    assert np.max((q[1] - q[0]) / v_ref) == pytest.approx(1.0)
    cut = allocate(q, v_ref, pump=PumpLimits(machine.hydraulics, 250e5, 0.9))
    assert cut.duration == pytest.approx(oil * 250e5 / (0.9 * power), rel=1e-9)  # 1.5747 s
    assert cut.duration == pytest.approx(1.5747, abs=1e-3)
    swing = allocate(q, v_ref, pump=PumpLimits(machine.hydraulics, 100e5, 0.9))
    assert swing.duration == pytest.approx(oil / (0.9 * pump), rel=1e-9)  # 1.2592 s
    assert allocate(q, v_ref).duration == pytest.approx(1.0)
    # a single small move stays at the reference velocity
    one = np.array([[0.0, 3.0, 4.0, 2.5], [0.0, 3.0, 4.0, 2.55]])
    assert allocate(one, v_ref, pump=PumpLimits(machine.hydraulics, 250e5, 0.9)).duration == pytest.approx(0.2)


# ---------------------------------------------------------------------- 5. the machine's own footprint


def test_footprint_cells_are_the_ground_the_machine_stands_on(machine):
    base = BasePose(1.0, 2.0, 0.5, np.radians(30.0))
    under = machine.spec.undercarriage
    heights = np.full(GRID.shape, 1.5)
    out = clear_footprint(heights, GRID, base, under.length, under.width, 0.3)
    xs, ys = GRID.centres()
    c, s = math.cos(base.yaw), math.sin(base.yaw)
    along, across = c * (xs - 1.0) + s * (ys - 2.0), -s * (xs - 1.0) + c * (ys - 2.0)
    inside = (np.abs(along) <= 2.47 + 0.3) & (np.abs(across) <= 1.60 + 0.3)
    assert np.all(out[inside] == 0.5) and np.all(out[~inside] == 1.5)
    assert inside.sum() == pytest.approx((4.94 + 0.6) * (3.2 + 0.6) / 0.01, rel=0.03)
    assert np.all(heights == 1.5)  # the map itself is left alone


def test_ghost_cells_beside_the_crawler_do_not_block_the_cycle(machine, planner):
    """A 1 m block along the crawler's side (the mapper's ghost cells): with the footprint margin the cycle
    plans; without it (margin 0) the approach from the dump side finds no path past the house."""
    xs, ys = GRID.centres()
    heights = np.where((np.abs(xs) <= 2.47) & (ys >= 1.6) & (ys <= 1.8), 1.0, 0.0)
    args = (HeightMap(GRID, heights), PlaneTerrain(kind="plane", height=-0.5), BasePose(), 0.0,
            start_pose(machine, (0.0, 6.5)), (0.0, 6.5))
    blocked = ExcavationPlanner(machine, PlannerConfig(footprint_margin=0.0)).plan_cycle(*args)
    assert blocked.outcome == Outcome.NO_COLLISION_FREE_PATH, blocked.message
    plan = planner.plan_cycle(*args)
    assert plan.ok, plan.message
    # a ghost on top of the tracks, under the house: the start itself would be in collision
    ghost = np.where((np.abs(xs) <= 2.0) & (np.abs(ys - 1.3) <= 0.3), 1.4, 0.0)
    start = args[4]
    raw = planner.collision_field(ghost, GRID, BasePose(), float(start[0]))
    cleared = planner.collision_field(clear_footprint(ghost, GRID, BasePose(), 4.94, 3.2, 0.3), GRID, BasePose(),
                                      float(start[0]))
    pose = planner.arm.pose_of(start)
    assert raw.clearance(raw.swing_index(start[None, 0]), pose)[0] < 0.0
    assert cleared.clearance(cleared.swing_index(start[None, 0]), pose)[0] > 0.15
    assert planner.plan_cycle(HeightMap(GRID, ghost), *args[1:]).ok
