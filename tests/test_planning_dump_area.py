"""The dump site as an area that fills (issue 11): where each load lands, when the area is full, and what a
mission's worth of loads makes of it — on the simulator's own soil model.

Known answers, each of which fails for its bug: the chooser takes the lowest place that takes the load (not
the centre, not a place whose pile would spread out of the area or into the tail-swing envelope); a full area
is ``DUMP_AREA_FULL``; the release clears the pile the map shows; ~11 m^3 dumped load by load, each landing
chosen from the heights the previous loads left, stays below the release height and out of the swing
envelope, where the same loads dumped at one point do not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dump_replay import replay_dump

from earthcut.backends.base import SiteSetup
from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.soil import deposit_pile
from earthcut.backends.sim.terrain import Terrain
from earthcut.model import BasePose, GridSpec
from earthcut.model.dump_area import SWING_CLEARANCE, DumpArea, envelope_clearance
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import PlaneTerrain
from earthcut.plugins.planning import Outcome
from earthcut.plugins.planning.dump_area import landings, release_height
from earthcut.plugins.planning.planner import ExcavationPlanner

GRID = GridSpec.covering((-12.0, 12.0), (-9.0, 9.0), 0.1)
TAN = math.tan(math.radians(36.0))  # the planner's default angle of repose; the sim's loam
WIDTH = 1.45  # the HX300 bucket: the edge a load pours over
TAIL = 3.2  # the HX300's tail swing radius
LOAD = 1.0  # bank m^3: a full 1.27 m^3 bucket of loam (swell 1.25)


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def bowl(centre: tuple[float, float], depth: float, radius: float) -> np.ndarray:
    """A conical dent (negative depth: a mound) on the level ground of :data:`GRID`."""
    xs, ys = GRID.centres()
    return -depth * np.clip(1.0 - np.hypot(xs - centre[0], ys - centre[1]) / radius, 0.0, None)


def across(point: np.ndarray, base: BasePose = BasePose()) -> np.ndarray:
    """The cutting edge's direction over ``point``: across the arm."""
    radial = point - np.array([base.x, base.y])
    return np.array([-radial[1], radial[0]]) / np.hypot(*radial)


# ---------------------------------------------------------------------- where one load goes


def test_the_lowest_place_that_takes_the_load_is_chosen():
    """A hollow (0.6 m deep, 1.2 m round) 1 m east of the centre, a mound 1 m west: the load goes into the hollow
    (its pile the lowest, to the chooser's 5 cm; on its flank the load fills it all the same), not onto the centre
    (where a level area starts) nor the mound; on level ground it goes to the centre."""
    area = DumpArea.disc(0.0, -6.0, 2.5, 1.5, 1.0)
    ground = bowl((1.0, -6.0), 0.6, 1.2) + bowl((-1.0, -6.0), -0.5, 1.0)
    found = landings(area, GRID, ground, BasePose(), LOAD, TAN, WIDTH, TAIL)
    assert np.hypot(*(found.points[0] - [1.0, -6.0])) < 0.6, found.points[0]
    # the same load on the level centre piles higher than in the hollow, and the ranking knows it
    centre = np.flatnonzero(np.hypot(*(found.points - [0.0, -6.0]).T) < 1e-9)
    assert found.pile_height[0] < found.pile_height[centre[0]] - 0.05
    assert found.pile_height[0] <= found.pile_height.min() + 0.05
    level = landings(area, GRID, np.zeros(GRID.shape), BasePose(), LOAD, TAN, WIDTH, TAIL)
    assert np.allclose(level.points[0], [0.0, -6.0])
    # a full load on level ground: the sim's pile over the edge's 1.45 m is 0.57 m high (cone + wedge at 36 deg)
    assert level.pile_height[0] == pytest.approx(0.57, abs=0.03)


def test_a_hollow_whose_pile_would_leave_the_area_or_enter_the_swing_envelope_is_not_taken():
    """The lowest ground is a hollow astride the area's rim: its pile would spread out of the area, so the load
    goes elsewhere. With an area drawn into the tail-swing envelope (validation refuses such an area; the planner
    keeps to it anyway), no chosen pile comes within the envelope plus its clearance."""
    area = DumpArea.disc(0.0, -6.0, 2.5, 1.5, 1.0)
    ground = bowl((0.0, -8.3), 0.6, 1.2)  # centred 0.2 m inside the rim
    found = landings(area, GRID, ground, BasePose(), LOAD, TAN, WIDTH, TAIL)
    assert np.hypot(*(found.points[0] - [0.0, -8.3])) > 0.8
    near = DumpArea.disc(0.0, -4.0, 2.0, 1.5, 1.0)  # reaches to 2.0 m from the swing axis
    found = landings(near, GRID, np.zeros(GRID.shape), BasePose(), LOAD, TAN, WIDTH, TAIL)
    assert len(found)
    terrain = Terrain(GRID, np.zeros(GRID.shape))
    p = found.points[0]
    deposit_pile(terrain, p - 0.5 * WIDTH * across(p), p + 0.5 * WIDTH * across(p), LOAD, TAN)
    xs, ys = GRID.centres()
    pile = terrain.heights > 0.02
    assert (np.hypot(xs[pile], ys[pile]) - TAIL).min() >= SWING_CLEARANCE - 0.1


def test_the_release_clears_the_pile_as_the_map_sees_it():
    """Over level ground the edge opens at the release height above the original ground; where the map shows a
    pile higher than the area allows (here 1.3 m, the limit 1.0 m), it opens the area's clearance above that."""
    area = DumpArea.disc(0.0, -6.0, 2.5, 1.5, 1.0, floor=0.2)
    point = np.array([0.0, -6.0])
    level = np.full(GRID.shape, 0.2)
    assert release_height(area, GRID, level, point, 0.7) == pytest.approx(0.2 + 1.5)
    xs, ys = GRID.centres()
    piled = level + np.where(np.hypot(xs - 0.5, ys + 6.0) <= 0.8, 1.3, 0.0)  # within a metre of the point
    assert release_height(area, GRID, piled, point, 0.7) == pytest.approx(0.2 + 1.3 + 0.5)
    assert release_height(area, GRID, level, point, 1.6) == pytest.approx(1.6 + 0.5)  # the load's own top


# ---------------------------------------------------------------------- the planner's answers


def mound() -> np.ndarray:
    """Level ground with a low mound to dig 7.5 m in front of the machine."""
    xs, ys = GRID.centres()
    return np.clip(0.6 - 0.3 * np.hypot(xs - 7.5, ys), 0.0, None)


def plan_with(planner, machine, heights: np.ndarray, area: DumpArea):
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), float(np.arctan2(area.centre[1], area.centre[0])))
    return planner.plan_cycle(HeightMap(GRID, heights), PlaneTerrain(kind="plane", height=0.0), BasePose(), 0.0,
                              start, area)


def test_the_planner_lands_the_load_in_the_area_and_says_full_when_it_is(planner, machine):
    area = DumpArea.disc(0.0, -6.0, 2.0, 1.5, 1.0)
    plan = plan_with(planner, machine, mound(), area)
    assert plan.ok, plan.message
    landing = plan.landing
    assert landing is not None and area.contains(landing.x, landing.y)
    assert landing.release_z == pytest.approx(1.5) and 0.0 < landing.pile_height <= 1.0
    # the area covered by soil 0.95 m high (the pile may rise to 1.0 m): no place takes a load
    xs, ys = GRID.centres()
    full = mound() + np.where(np.hypot(xs, ys + 6.0) <= 2.6, 0.95, 0.0)
    plan = plan_with(planner, machine, full, area)
    assert plan.outcome == Outcome.DUMP_AREA_FULL, plan.message
    assert "is full" in plan.message and "at most 1.00 m high" in plan.message


def test_a_load_lands_where_the_planner_chose_in_the_simulator(planner, machine):
    """The planned convey and dump phases played on the simulator (the arm put at each 50 ms sample), the area
    already holding a pile where a level one would start: the load lands within 0.5 m of the chosen point."""
    area = DumpArea.disc(0.0, -6.0, 2.0, 1.5, 1.0)
    ground = mound() + bowl((0.0, -6.0), -0.6, 1.0)  # a first load's pile at the centre
    plan = plan_with(planner, machine, ground, area)
    assert plan.ok, plan.message
    chosen = np.array([plan.landing.x, plan.landing.y])
    assert np.hypot(*(chosen - [0.0, -6.0])) > 0.5  # beside the existing pile, not on it
    site = scenarios.flat_site(x_range=(-12.0, 12.0), y_range=(-9.0, 9.0), cell=0.1, dump_site=(0.0, -6.0, 0.0))
    sim = SimBackend(machine, SiteSetup(grid=site.grid, initial_heights=ground, start=site.start,
                                        dump_site=site.dump_site), scenarios.quiet(), seed=0)
    sim.start()
    gain, gx, gy = replay_dump(sim, plan, min(plan.expected_volume, sim.soil.capacity))
    landed = np.array([(gx * gain).sum(), (gy * gain).sum()]) / gain.sum()
    assert np.hypot(*(landed - chosen)) < 0.5, (landed, chosen)


# ---------------------------------------------------------------------- a mission's worth of loads


def dump_series(area: DumpArea, count: int, chooser: bool, point: np.ndarray | None = None) -> Terrain:
    """``count`` full loads laid by the simulator's deposit model, each landing chosen from the heights the loads
    before it left (``chooser``), or all at ``point``."""
    terrain = Terrain(GRID, np.zeros(GRID.shape))
    for _ in range(count):
        if chooser:
            found = landings(area, GRID, terrain.heights, BasePose(), LOAD, TAN, WIDTH, TAIL)
            assert len(found), "the area filled before the series ended"
            p = found.points[0]
        else:
            p = point
        deposit_pile(terrain, p - 0.5 * WIDTH * across(p), p + 0.5 * WIDTH * across(p), LOAD, TAN)
    return terrain


def pile_figures(terrain: Terrain) -> tuple[float, float]:
    """Peak height and nearest distance of the pile (ground raised > 2 cm) outside the tail-swing circle."""
    xs, ys = GRID.centres()
    pile = terrain.heights > 0.02
    clearance = envelope_clearance(np.column_stack([xs[pile], ys[pile]]), [BasePose()], TAIL)
    return float(terrain.heights.max()), float(clearance.min())


def test_eleven_cubic_metres_spread_over_the_area_stay_below_the_release_height_and_out_of_the_swing_envelope():
    """11 full loads (11 m^3) into a 3 m disc 7 m behind the machine, released 1.4 m up, the pile allowed 1.0 m:
    spread by the chooser, the pile peaks at 1.0 m and keeps 0.5 m outside the tail swing. The same loads at the
    area's centre make a 1.47 m cone, above the release height; at one point 5 m behind the machine (slope45's
    dump site before it became an area) the cone's toe comes 2.9 m from the swing axis, inside the 3.2 m tail
    swing."""
    area = DumpArea.disc(-7.0, 0.0, 3.0, 1.4, 1.0)
    spread = dump_series(area, 11, chooser=True)
    peak, clearance = pile_figures(spread)
    assert peak <= area.max_pile_height + 0.02 < area.release_height
    assert clearance >= SWING_CLEARANCE
    xs, ys = GRID.centres()
    assert np.hypot(xs - -7.0, ys)[spread.heights > 0.02].max() <= 3.0 + 0.1  # and inside the area
    assert spread.volume() == pytest.approx(11.0, rel=1e-6)

    centred = dump_series(area, 11, chooser=False, point=np.array([-7.0, 0.0]))
    assert pile_figures(centred)[0] > area.release_height
    close = dump_series(area, 11, chooser=False, point=np.array([-5.0, 0.0]))
    assert pile_figures(close)[1] < 0.0
