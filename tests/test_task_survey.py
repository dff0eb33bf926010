"""``MapCoversRoi``: waiting for the map, and the survey swing when the arm hides the first work.

The leaf is ticked at 10 Hz against the kinematic backend (tests/task_world.py: ``q' = u``
exactly) with the tracking MPC; the mapper's coverage is scripted from what the swing has
done so far, as the boom LiDAR's scan plane only sweeps the work when the cabin swings.
"""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.survey import MapCoversRoi
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.plugins.base import Plugin
from task_world import KinematicBackend, SoilLevel, TrackingMpc

ROI = np.array([[6.0, -1.0], [8.0, -1.0], [8.0, 1.0], [6.0, 1.0]])
GRID = GridSpec((-10.0, -10.0), 0.25, (80, 80))


class SweepCoverage(Plugin):
    """Coverage ``before`` until the swing has been ``needed`` away from where it started, then 1."""

    family = "mapping"

    def __init__(self, machine, backend: KinematicBackend, before: float, needed: float = math.radians(15.0)):
        super().__init__(machine)
        self.backend, self.before, self.needed = backend, before, needed
        self.start = float(backend.q[0])
        self.swept = 0.0

    def coverage(self, roi, max_variance=None) -> float:
        self.swept = max(self.swept, abs(float(self.backend.q[0]) - self.start))
        return 1.0 if self.swept >= self.needed else self.before


def run_leaf(machine, before: float, ground: np.ndarray | None = None, seconds: float = 60.0, **config):
    """Tick the leaf until it finishes; returns (status, leaf, backend, swings seen each tick)."""
    py_trees.blackboard.Blackboard.clear()
    backend = KinematicBackend(machine, SoilLevel(0.0), machine.mid_stroke())
    mapper = SweepCoverage(machine, backend, before)
    context = MissionContext(machine=machine)
    context.bind(backend, {"mapping": mapper, "mpc": TrackingMpc(machine)})
    leaf = MapCoversRoi(config=MapCoversRoi.Config(**config), context=context)
    below = float(machine.kinematics.tip_position(machine.mid_stroke())[2]) - 1.0  # 1 m under the bucket
    heights = np.full(GRID.shape, below) if ground is None else ground
    for key, value in ((keys.ROI, ROI), (keys.ELEVATION_MAP, HeightMap(GRID, heights, np.full(GRID.shape, 1e-4)))):
        py_trees.blackboard.Blackboard.set(key, value)
    swings = []
    status = Status.INVALID
    for _ in range(int(seconds * 10)):
        status = leaf.tick_once() or leaf.status
        swings.append(float(backend.q[0]))
        if leaf.status in (Status.SUCCESS, Status.FAILURE):
            break
        backend.advance(0.1)
    return leaf.status, leaf, backend, np.array(swings)


def test_a_map_that_already_covers_the_work_succeeds_at_once_without_moving(machine):
    status, leaf, backend, swings = run_leaf(machine, before=0.97)
    assert status == Status.SUCCESS and len(swings) == 1
    assert not backend.commands


def test_a_hidden_work_is_surveyed_by_swinging_both_ways_and_back(machine):
    status, leaf, backend, swings = run_leaf(machine, before=0.6, survey_swing=30.0, settle=2.0)
    assert status == Status.SUCCESS, leaf.feedback_message
    start = swings[0]
    # nothing moves while the map settles (2 s), then the cabin swings to each side and back
    assert np.ptp(swings[:20]) < 1e-9
    assert swings.max() - start == pytest.approx(math.radians(30.0), abs=math.radians(3.0))
    assert start - swings.min() == pytest.approx(math.radians(30.0), abs=math.radians(3.0))
    assert abs(swings[-1] - start) < math.radians(3.0)
    # the other joints hold the posture
    assert np.abs(backend.q[1:] - machine.mid_stroke()[1:]).max() < 0.03


def test_a_survey_that_sees_too_little_fails_with_a_reason_after_the_timeout(machine):
    status, leaf, _, _ = run_leaf(machine, before=0.6, survey_swing=5.0, timeout=20.0)
    assert status == Status.FAILURE
    assert "only 60% of the first work seen after 20 s" in leaf.feedback_message and "surveyed" in leaf.feedback_message


def test_the_survey_swings_only_where_the_bucket_clears_the_mapped_ground(machine):
    """A bank mapped on the left of the arm stops the swing to that side; the right side is swept in full."""
    q0 = machine.mid_stroke()
    tip = machine.kinematics.tip_position(q0)
    xs, ys = GRID.centres()
    bearing = np.arctan2(ys, xs)
    radius = np.hypot(xs, ys)
    bank = (bearing > math.radians(12.0)) & (np.abs(radius - math.hypot(tip[0], tip[1])) < 2.0)
    ground = np.where(bank, tip[2] + 0.5, tip[2] - 1.0)  # higher than the bucket where it would swing over the bank
    status, leaf, _, swings = run_leaf(machine, before=0.6, ground=ground, survey_swing=30.0,
                                       seconds=80.0)
    start = swings[0]
    assert swings.max() - start < math.radians(12.0)  # stopped short of the bank
    assert start - swings.min() == pytest.approx(math.radians(30.0), abs=math.radians(3.0))
    assert status == Status.SUCCESS
