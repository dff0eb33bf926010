"""A shelf left on a 60 deg face is graded from the top of the face, not given up as out of reach.

The face60 landscape mission (missions/landscapes/face60.yaml: a 68 deg bank cut back to a 60 deg face)
failed with 713 TARGET_UNREACHABLE: normal digging had cut the bench, and a shelf of soil stood on the
lower face, up to 0.65 m above the target. On a face that steep a grading pass keeps only a few litres
in its tilted bucket, so a pass entered on the finished bench must curl out as it turns down the face;
curled out there it spills some of what it took, and the pass that backs the curl-out off onto the bench
takes nothing. The planner used to give up at that point ("no grading pass reaches") with the spilling
pass, which takes the face's soil, in hand. The scene here is that situation with its numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model import BasePose, GridSpec
from earthcut.model.grid import HeightMap
from earthcut.model.terrain import SlopeTerrain, heights
from earthcut.plugins.planning import Outcome, ProfileKind
from earthcut.plugins.planning.planner import ExcavationPlanner

TARGET = SlopeTerrain(kind="slope", angle=60.0, direction=0.0, toe=6.5, height=1.0)  # crest at 7.08 m
BANK = SlopeTerrain(kind="slope", angle=68.0, direction=0.0, toe=6.2, height=1.3)  # the bank it was cut from
SHELF = 0.8  # m: what normal digging left of the bank below the finished bench
GRID = GridSpec.covering((-4.0, 12.0), (-4.0, 4.0), 0.1)


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def shelf_map() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs, ys = GRID.centres()
    target = heights(TARGET, xs, ys)
    bank = heights(BANK, xs, ys)
    current = np.maximum(target, np.where(xs < 7.1, np.minimum(bank, SHELF), target))
    return xs, target, current


def test_the_shelf_on_a_60_deg_face_gets_a_grading_pass(machine, planner):
    xs, target, current = shelf_map()
    on_face = (xs > 6.6) & (xs < 7.1)
    assert (current - target)[on_face].max() > 0.5  # the scene: half a metre of soil on the face
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), np.pi / 2)
    plan = planner.plan_cycle(HeightMap(GRID, current), TARGET, BasePose(), 0.0, start, (0.0, 6.5),
                              kind=ProfileKind.TIP_GRADING)
    assert plan.outcome == Outcome.OK and plan.kind == ProfileKind.TIP_GRADING, plan.message
    profile = plan.profile
    assert profile.volume > 0.1  # m^3: a real share of the ~0.5 m^3 on the face in this lane
    tip = profile.tip[profile.grading]
    assert tip[:, 0].min() < 7.0 and tip[:, 0].max() > 6.9  # the pass runs on the face below the crest
    # and never below the target on the way: on the face the 2 cm grading offset; round the crest the plane's
    # 4 cm bins cut the 60 deg corner by up to 0.04 m * tan(60 deg) / 4 = 1.7 cm
    below = heights(TARGET, tip[:, 0], np.zeros(len(tip))) - tip[:, 1]
    assert below.max() <= 0.02
    assert np.all(below[tip[:, 0] < 7.0] <= -0.015)


def test_the_mound_at_a_60_deg_toe_is_graded_by_a_pass_that_turns_round_it(machine, planner):
    """What the shelf's passes leave (face60's map after them): a mound in the toe, 0.3 m over the target where
    the face meets the floor. No one cutting angle gets round that toe: on the face only 12-20 deg keep the
    shell off the target, on the floor in front only 30-65 deg keep the heel out of the face. The pass turns
    its angle round the toe — and only there — and its edge stays within the final tolerance of the target
    through the toe (the rounding of the corner, docs/planning.md)."""
    from test_planning_checker import turning_problem

    xs, ys = GRID.centres()
    target = heights(TARGET, xs, ys)
    current = np.where(xs < 6.9, np.maximum(target, 0.62 * (xs - 6.0)), target)  # floor at 6.0 m to face at ~6.85 m
    assert (current - target)[np.abs(xs - 6.5) < 0.05].max() > 0.25
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), np.pi / 2)
    plan = planner.plan_cycle(HeightMap(GRID, current), TARGET, BasePose(), 0.0, start, (0.0, 6.5),
                              kind=ProfileKind.TIP_GRADING)
    assert plan.outcome == Outcome.OK and plan.kind == ProfileKind.TIP_GRADING, plan.message
    profile = plan.profile
    assert profile.volume > 0.1
    q = profile.q[profile.grading]
    site = machine.kinematics.tip_position(q, BasePose())
    toe = (site[:, 0] > 6.2) & (site[:, 0] < 6.8)
    assert toe.sum() > 5  # the pass goes round the toe
    over = site[toe, 2] - heights(TARGET, site[toe, 0], site[toe, 1])
    assert over.max() <= 0.10 and over.min() >= -0.02
    # the cutting angle, from the model's own bucket outline: it changes round the toe, within the machine's
    # range, and only there
    outline = machine.bucket_outline(q)
    pose = machine.kinematics.planar(q)
    d = np.diff(pose.tip, axis=0)
    bottom = outline[1:, 0] - outline[1:, 1]
    angle = (np.arctan2(bottom[:, 1], bottom[:, 0]) - np.arctan2(d[:, 1], d[:, 0]) + np.pi) % (2 * np.pi) - np.pi
    step = np.linalg.norm(d, axis=1)
    moving = step > 1e-4
    assert np.ptp(angle[moving]) > np.radians(5.0)  # it does turn
    assert turning_problem(machine, TARGET, BasePose(), site[1:][moving], angle[moving], step[moving]) is None
