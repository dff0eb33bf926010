"""What the planner says it can finish from a base location, before any ground is known.

``ExcavationPlanner.finishable`` answers, per site point, whether a tip-grading pose stands
on the target there; the mission checks build on it. Known answers from the machine model:
the reach (no pose beyond the workspace), the nearest radius worked (half the crawler length
plus 1 m), and a face rising away from the machine, which can be graded down to its toe only
from far enough back (docs/planning.md).
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model import BasePose
from earthcut.model.terrain import PlaneTerrain, SlopeTerrain
from earthcut.plugins.planning.planner import ExcavationPlanner


@pytest.fixture(scope="module")
def planner(machine):
    return ExcavationPlanner(machine)


def test_level_ground_is_finishable_between_the_nearest_radius_and_the_reach(machine, planner):
    r = np.arange(1.0, 13.0, 0.1)
    points = np.column_stack([r, np.zeros_like(r)])
    ok = planner.finishable(PlaneTerrain(kind="plane", height=0.0), BasePose(), points)
    lo, hi = r[ok].min(), r[ok].max()
    assert lo == pytest.approx(planner.r_near, abs=0.15)
    far = float(machine.reach_table.limits(np.array([0.0]))[1][0])  # farthest tip radius at track level
    # out at the reach the bucket takes no grading pose (and the entry ramp starts farther out still)
    assert far - 2.5 < hi <= far - planner.config.reach_margin + 0.05
    assert ok[(r >= lo) & (r <= hi)].all()  # one stretch


def test_the_answer_turns_with_the_base_pose(planner):
    target = PlaneTerrain(kind="plane", height=0.0)
    ahead = planner.finishable(target, BasePose(), np.array([[7.0, 0.0]]))
    turned = planner.finishable(target, BasePose(x=2.0, y=1.0, yaw=np.pi / 2), np.array([[2.0, 8.0]]))
    assert ahead.all() and turned.all()
    behind = planner.finishable(target, BasePose(x=2.0, y=1.0, yaw=np.pi / 2), np.array([[2.0, 1.0 + 20.0]]))
    assert not behind.any()


def test_a_face_close_to_the_machine_is_finishable_only_from_farther_back(planner):
    """A 45 deg face whose toe is 4.6 m from the swing axis: the toe is out of every grading pose; 0.5 m farther
    back the whole face is in."""
    target = SlopeTerrain(kind="slope", angle=45.0, direction=0.0, toe=4.6, height=1.5)
    x = np.arange(4.5, 6.6, 0.1)
    points = np.column_stack([x, np.zeros_like(x)])
    near = planner.finishable(target, BasePose(), points)
    back = planner.finishable(target, BasePose(x=-0.5), points)
    assert not near.all() and back.all()
    assert not near[(x > 4.6) & (x < 5.1)].all()  # the part just past the toe
