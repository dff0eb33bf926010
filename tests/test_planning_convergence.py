"""Repeated dig cycles on a simulated cut converge to the target.

Each planned cut is applied to a height grid the way the planner cannot see: the lane
of the bucket width along the excavation plane is lowered to the trace of the cutting
edge, computed here from the phase-2 trajectory with the machine model. The next cycle
plans on the new grid. The ground must come within the tip-grading threshold by normal
digging, then tip grading must bring it within 10 cm of the target (never more than
2 cm below it) over the stretch grading reaches, and the planner must then say
NOTHING_TO_DIG.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive.mission.loader import base_poses, dump_area
from earthcut.executive.mission.schema import Mission
from earthcut.model import BasePose, GridSpec
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import PlaneTerrain, SlopeTerrain, UnevenTerrain, heights, rasterize
from earthcut.model.yamlfile import read_yaml, validate
from earthcut.plugins.planning import Outcome, ProfileKind
from earthcut.plugins.planning.planner import ExcavationPlanner
from earthcut.plugins.planning.time_allocation import allocate
from test_planning_checker import Case, Cut, HeightMapTerrain, check_plan, dense

FINAL_TOLERANCE = 0.10
SLOPE45 = Path(__file__).resolve().parents[1] / "missions" / "slope45.yaml"


def apply_cut(machine, grid: GridSpec, ground: np.ndarray, base: BasePose, swing: float, plan) -> np.ndarray:
    """The grid after the planned cut: the bucket's lane lowered to the cutting edge's trace.

    The trace is sampled along the path at a density of its own (every 0.02 s at the reference
    velocities), so that the ground does not depend on how the planner allocates time.
    """
    q = dense(allocate(plan.phase("cut").q, machine.hydraulics.reference_velocity), 0.02)
    tips = machine.kinematics.planar(q).tip
    cut = Cut(machine, base, swing, tips)
    xs, ys = grid.centres()
    return cut.ground(HeightMapTerrain(grid, ground), np.stack([xs, ys, ground], axis=-1))


@dataclass
class CycleCase(Case):
    """A checker case on the ground as cut so far, starting where the last cycle ended."""

    start: np.ndarray | None = None

    def start_q(self, machine) -> np.ndarray:
        return self.start


def run_cycles(machine, planner, target, ground, grid, base, swing, dump, limit=20, check=False):
    """Plan and apply cycles until the planner stops; returns the history.

    With ``check``, every planned cycle is also verified by the checker against the ground
    as cut so far (the plans and their reports are in the history).
    """
    q = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0),
                                  float(np.arctan2(dump[1] - base.y, dump[0] - base.x) - base.yaw))
    history, previous = [], None
    for _ in range(limit):
        plan = planner.plan_cycle(HeightMap(grid, ground), target, base, swing, q, dump, previous=previous)
        report = None
        if check and plan.ok:
            case = CycleCase("cycle", HeightMapTerrain(grid, ground), target, base, swing, dump, "cycle", grid, q)
            report = check_plan(machine, case, plan)
        history.append((plan, ground) + ((report,) if check else ()))
        if not plan.ok:
            break
        ground = apply_cut(machine, grid, ground, base, swing, plan)
        previous, q = plan.kind, plan.phases[-1].q[-1]
    return history, ground


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


@pytest.mark.parametrize("target", [PlaneTerrain(kind="plane", height=-0.6),
                                    SlopeTerrain(kind="slope", angle=8.0, direction=0.0, toe=4.0, height=1.0,
                                                 base_height=-1.2)], ids=["pit", "sloped-floor"])
def test_cycles_converge_to_the_target(machine, planner, target):
    base, swing, dump = BasePose(), 0.0, (0.0, 6.5)
    grid = GridSpec.covering((-4.0, 14.0), (-6.0, 6.0), 0.1)
    history, ground = run_cycles(machine, planner, target, np.zeros(grid.shape), grid, base, swing, dump)
    last = history[-1][0]
    assert last.outcome == Outcome.NOTHING_TO_DIG, last.message
    kinds = [plan.kind for plan, _ in history if plan.ok]
    assert kinds[0] == ProfileKind.NORMAL and ProfileKind.TIP_GRADING in kinds
    # grading chosen for itself (not normal digging's fallback when it finds no cut: "...; tip grading instead")
    graded = [plan.kind == ProfileKind.TIP_GRADING and plan.message.startswith("tip grading")
              for plan, _ in history if plan.ok]
    first_grade = graded.index(True)
    assert ProfileKind.NORMAL not in kinds[first_grade:]  # no soil piled up here: no switching back
    assert len(kinds) <= 12
    # the lane of the plane over the stretch grading reaches
    sel = last.selection
    xs, ys = grid.centres()
    lane = (np.abs(ys) <= 0.45 * machine.spec.bucket.width) & (xs >= sel.grade_near) & (xs <= sel.grade_far)
    error = (ground - heights(target, xs, ys))[lane]
    # normal digging left the ground within (about) the threshold before grading took over, where it can
    # work: in the first metre of the grading stretch the bucket takes no penetrating pose (the stick is
    # pulled in), and the grading passes take the soil there
    before_grading = history[first_grade][1]
    left = (before_grading - heights(target, xs, ys))[lane & (xs >= sel.grade_near + 1.0)]
    assert left.max() <= planner.config.grading_threshold + 0.05
    assert error.max() <= FINAL_TOLERANCE
    assert error.min() >= -0.02
    assert np.abs(error).mean() <= 0.05


def test_soil_that_piles_back_up_switches_tip_grading_back_to_normal_digging(machine, planner):
    base, swing = BasePose(), 0.0
    grid = GridSpec.covering((-4.0, 14.0), (-6.0, 6.0), 0.1)
    target = PlaneTerrain(kind="plane", height=-0.6)
    xs, ys = grid.centres()
    within = np.full(grid.shape, -0.5)  # 10 cm above the target: tip grading
    plane = planner.excavation_plane(HeightMap(grid, within), target, base, swing)
    assert planner.select(plane).kind == ProfileKind.TIP_GRADING
    piled = within + 0.7 * np.exp(-((xs - 8.0) ** 2 + ys**2) / 1.5)  # a pile slips back in
    plane = planner.excavation_plane(HeightMap(grid, piled), target, base, swing)
    assert planner.select(plane, previous=ProfileKind.TIP_GRADING).kind == ProfileKind.NORMAL
    small = within + 0.05 * np.exp(-((xs - 8.0) ** 2 + ys**2) / 1.5)  # a little is left to grading
    plane = planner.excavation_plane(HeightMap(grid, small), target, base, swing)
    assert planner.select(plane, previous=ProfileKind.TIP_GRADING).kind == ProfileKind.TIP_GRADING


def test_the_papers_45_degree_face_is_tip_graded_over_the_whole_roi(machine, planner):
    """slope45.yaml from its middle base: floor, toe, face and bench finished over the ROI's length.

    The face (45 deg, 1.5 m high, toe 6.5 m from the swing axis, as the paper's layout has it)
    starts as normal digging leaves it: 15 cm above the target, within the tip-grading
    threshold, with a few centimetres of roughness. Every grading pass must satisfy every
    constraint on the ground as cut so far, and the planner then says NOTHING_TO_DIG. Along the
    lane of the plane, the ROI ends up within the final tolerance, never more than 2 cm below
    the target, and on average within 3 cm (the paper's result on the real machine: 7.4 cm).
    """
    spec = validate(Mission, read_yaml(SLOPE45))
    base, dump, target = base_poses(spec)[1], dump_area(spec).centre, spec.target
    grid = GridSpec.covering(spec.site.area.x, spec.site.area.y, spec.site.cell)
    left = UnevenTerrain(kind="uneven", amplitude=0.03, wavelength=1.5, seed=7,
                         base=target.model_copy(update={"base_height": target.base_height + 0.15}))
    initial = rasterize(left, grid)
    history, ground = run_cycles(machine, planner, target, initial, grid, base, 0.0, dump, limit=8, check=True)
    *passes, (last, _, _) = history
    assert passes and all(plan.kind == ProfileKind.TIP_GRADING for plan, _, _ in passes)
    for plan, _, report in passes:
        assert report.ok, report.problems
    assert last.outcome == Outcome.NOTHING_TO_DIG, last.message
    xs, ys = grid.centres()
    lane = np.abs(ys - base.y) <= 0.45 * machine.spec.bucket.width
    error = (ground - heights(target, xs, ys))[lane & (xs >= 5.0) & (xs <= 8.0)]  # the ROI along the lane
    assert error.max() <= FINAL_TOLERANCE
    assert error.min() >= -0.02
    assert np.abs(error).mean() <= 0.03


@pytest.mark.parametrize("angle, toe, excess, finished", [
    (30.0, 6.5, 0.2, [(4.2, 9.2)]),  # floor, toe, face and bench out to the reach
    (45.0, 7.5, 0.2, [(4.2, 9.1)]),
    pytest.param(55.0, 6.5, 0.1, [(4.2, 9.1)], marks=pytest.mark.xfail(
        reason="the toe of a 55 deg face keeps 9-10 cm, at the final tolerance: the rounding (ds * toe / 4 = 7 cm) "
               "and passes that do not quite get round it; a circular fillet sized to the bucket's plate would leave "
               "less", strict=False)),
], ids=["30deg", "45deg-far", "55deg"])
def test_grading_passes_over_a_rising_face_satisfy_every_constraint(machine, planner, angle, toe, excess, finished):
    """Faces rising away from the machine, left within the threshold: every pass is checked on the ground so far.

    Passes come down the face, round its toe (the grading line rounds the concave kink, see
    docs/planning.md) and go on along the floor; they round the crest (the bucket turning with
    the line) and are entered from above the ground — never started with the bucket's back in
    the bank or its edge buried under a ramp that does not come out of the ground. The stretches
    ``finished`` (radii) end within the final tolerance; the planner then says NOTHING_TO_DIG.
    """
    target = SlopeTerrain(kind="slope", angle=angle, direction=0.0, toe=toe, height=1.5)
    grid = GridSpec.covering((-4.0, 14.0), (-6.0, 6.0), 0.1)
    xs, ys = grid.centres()
    start = heights(target, xs, ys) + excess
    history, ground = run_cycles(machine, planner, target, start, grid, BasePose(), 0.0, (0.0, 6.5), limit=8,
                                 check=True)
    *passes, (last, _, _) = history
    assert passes and last.outcome == Outcome.NOTHING_TO_DIG, last.message
    for plan, _, report in passes:
        assert report.ok, report.problems
    lane = np.abs(ys) <= 0.45 * machine.spec.bucket.width
    error = ground - heights(target, xs, ys)
    for lo, hi in finished:
        stretch = error[lane & (xs >= lo) & (xs <= hi)]
        assert stretch.max() <= FINAL_TOLERANCE and stretch.min() >= -0.02, (lo, hi)
