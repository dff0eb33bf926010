"""A grading pass does not carry its soil over a crest and pour it down the face below.

Round the crest of a face the bucket turns down with the grading line; out of the soil, its
opening tilted past the spill angle, it pours out what it collected on the bench, and the soil
runs down the face to its toe (the simulator showed 15-30 cm mounds at the toes of finished
lanes). So a pass that collected soil on a bench ends there, unless it is still cutting on the
way down (soil on the face too: the bucket drags it along and holds it).
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model import BasePose, GridSpec
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import PlaneTerrain, SlopeTerrain, heights
from earthcut.model.work_share import polygon_contains
from earthcut.plugins.planning import ProfileKind
from earthcut.plugins.planning.planner import ExcavationPlanner
from soil_replay import replay

TARGET = SlopeTerrain(kind="slope", angle=45.0, direction=0.0, toe=6.5, height=1.5)  # crest at 8.0 m
GRID = GridSpec.covering((-4.0, 14.0), (-4.0, 4.0), 0.1)


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def grading_pass(machine, planner, soil_on: str):
    xs, ys = GRID.centres()
    target = heights(TARGET, xs, ys)
    extra = np.where(xs > 8.1, 0.15, 0.0) if soil_on == "bench" else np.full(xs.shape, 0.15)
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), np.pi / 2)
    plan = planner.plan_cycle(HeightMap(GRID, target + extra), TARGET, BasePose(), 0.0, start, (0.0, 6.5),
                              kind=ProfileKind.TIP_GRADING)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    return plan.profile.tip[plan.profile.grading]


def test_soil_collected_on_the_bench_is_not_carried_down_the_face(machine, planner):
    tip = grading_pass(machine, planner, "bench")
    assert tip[:, 0].min() >= 8.0 - 0.1  # the pass ends at the crest
    assert np.all(tip[:, 1] >= 1.5 - 0.01)


def test_a_pass_still_cutting_goes_on_down_the_face(machine, planner):
    tip = grading_pass(machine, planner, "everywhere")
    assert tip[:, 0].min() < 6.5  # over the crest, down the face, round the toe onto the floor


def test_a_pass_that_must_end_at_once_gives_way_to_one_entered_nearer(machine):
    """The map a slope30 mission (missions/landscapes/slope30.yaml) stalled on at its second base location:
    14 cm of soil at the toe, the share within 10 cm over 81 % of its cells. The pass entered farthest out
    starts on the batter beyond the share, out of the soil, and would pour its first shavings down it at
    once, so it ends taking almost nothing; the planner answered that no grading pass reached the rest,
    and normal digging found no cut. A pass entered nearer, below where that one would pour, grades it."""
    from pathlib import Path

    from earthcut.executive.mission import load_mission
    from earthcut.model.work_share import polygon_contains, work_shares

    root = Path(__file__).resolve().parents[1]
    mission = load_mission(root / "missions" / "landscapes" / "slope30.yaml")
    with np.load(root / "tests" / "data" / "slope30_grading_stall_map.npz") as data:
        grid = GridSpec((float(data["origin"][0]), float(data["origin"][1])), float(data["cell"]),
                        data["heights"].shape)
        heights_map = HeightMap(grid, data["heights"].astype(float))
    share = work_shares(mission.roi_polygon(), mission.base_poses(), float(machine.spec.bucket.width))[1]
    region = lambda x, y: polygon_contains(share.polygon, np.asarray(x, float), np.asarray(y, float),  # noqa: E731
                                           edge=1.0)
    plan = ExcavationPlanner(mission.machine).plan_cycle(
        heights_map, mission.spec.target, share.base, share.planes[0], mission.machine.mid_stroke(),
        mission.dump_area(), kind=ProfileKind.TIP_GRADING, region=region)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    assert plan.expected_volume > 0.1
    tip = plan.profile.tip[plan.profile.grading]
    assert tip[:, 0].min() < 7.2  # into the soil left over the lowest metre of the face (r = 6.45-7.35 m)


def test_a_pass_entered_down_the_batter_beyond_the_share_is_not_cut_short_by_its_empty_bucket(machine, planner):
    """The quick mission's third cycle: the share (x = 6-8 m) lowered 15 cm into a 10 deg slope, the pass entered
    at ~9.1 m, beyond it, down the batter (steeper than loose soil stands) with its bucket tilted past the spill
    angle but empty. Nothing can pour from an empty bucket: the pass goes on over the share. (It ended on the
    batter after 0.03 m^3; a mission spent two cycles on such passes before one took the 1.1 m^3.)"""
    xs, ys = GRID.centres()
    ground = SlopeTerrain(kind="slope", angle=10.0, direction=0.0, toe=5.0, height=1.0)
    current = heights(ground, xs, ys) - np.where((xs > 6.0) & (xs < 8.6) & (np.abs(ys) < 1.0), 0.15, 0.0)
    share = np.array([[6.0, -1.0], [8.0, -1.0], [8.0, 1.0], [6.0, 1.0]])

    def region(x, y):
        return polygon_contains(share, np.asarray(x, float), np.asarray(y, float), edge=1.0)

    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), 0.07)
    plan = planner.plan_cycle(HeightMap(GRID, current), PlaneTerrain(kind="plane", height=0.0), BasePose(), 0.07,
                              start, (4.0, -4.6), kind=ProfileKind.TIP_GRADING, region=region)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    assert plan.profile.volume >= 0.8  # the share's soil above the grading line in this plane: ~1.1 m^3
    grading = plan.profile.tip[plan.profile.grading]
    # graded into the share (not cut short on the batter), and curled out before the edge leaves the soil with
    # more than the tilted bucket keeps: the share's near edge is the ground the bucket climbs out onto
    assert grading[:, 0].min() <= 7.0


@pytest.mark.parametrize("layer", [0.10, 0.15, 0.25])
def test_the_curl_out_at_the_crest_keeps_what_the_pass_collected(machine, planner, layer):
    """The pass that grades a bench ends at its crest; its curl-out must not pour the load down the face.

    Measured on the simulator's soil model (the cut replayed through it, :mod:`soil_replay`): the curl-out
    started at the crest, the edge out of the soil with the bucket tilted past its spill angle, poured
    0.06 m^3 of a 0.19 m^3 load (15 cm on the bench) and 0.24 of 0.36 m^3 (25 cm): the toe mounds of the
    slope45 mission's finished lanes. Curled out earlier, still in the soil, it keeps it all."""
    xs, ys = GRID.centres()
    ground = heights(TARGET, xs, ys) + np.where(xs > 8.1, layer, 0.0)
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), np.pi / 2)
    plan = planner.plan_cycle(HeightMap(GRID, ground), TARGET, BasePose(), 0.0, start, (0.0, 6.5),
                              kind=ProfileKind.TIP_GRADING)
    assert plan.ok and plan.kind == ProfileKind.TIP_GRADING, plan.message
    profile = plan.profile
    sim = replay(machine, profile.tip, planner.arm.pose_of(profile.q).bucket_angle, float(profile.q[0, 0]), GRID,
                 ground)
    assert sim.taken >= 0.8 * plan.expected_volume  # the pass did grade the bench
    assert sim.poured <= 0.01, sim.pours
