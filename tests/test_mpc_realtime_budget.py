"""The MPC's solve is bounded by wall time on a real-time backend only: the tracker asks the plugin for its budget
with the backend's ``realtime`` before each reference."""

from __future__ import annotations

import py_trees
import pytest
from py_trees.common import Status

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.leaf import Leaf
from earthcut.behaviours.reference_tracking import EndTolerance, ReferenceTracker
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.osqp_mpc import NO_TIME_LIMIT, OsqpMpc
from task_world import KinematicBackend, SoilLevel, TrackingMpc


class Idle(Leaf):
    """A leaf that only lends the tracker its context and plugin gate."""

    summary = "test leaf"

    def update(self) -> Status:
        return Status.SUCCESS


def tracker_on(machine, mpc, realtime: bool) -> ReferenceTracker:
    py_trees.blackboard.Blackboard.clear()
    backend = KinematicBackend(machine, SoilLevel(0.0), machine.mid_stroke())
    backend.realtime = realtime  # type: ignore[misc]
    context = MissionContext(machine=machine)
    context.bind(backend, {"mpc": mpc})
    return ReferenceTracker(Idle(context=context), scenarios.dig_cycle(1), 0.0, EndTolerance())


@pytest.mark.parametrize("realtime", [True, False])
def test_the_tracker_sets_osqp_time_limit_from_the_backend(machine, realtime):
    mpc = OsqpMpc(machine, OsqpMpc.Config(realtime_budget_s=0.03))
    tracker = tracker_on(machine, mpc, realtime)
    assert tracker.fault is None
    expected = 0.03 if realtime else NO_TIME_LIMIT
    assert mpc._solver.settings.time_limit == pytest.approx(expected)
    # a simulated reference after a real-time one drops the budget again
    tracker_on(machine, mpc, not realtime)
    assert mpc._solver.settings.time_limit == pytest.approx(NO_TIME_LIMIT if realtime else 0.03)


def test_a_plugin_without_a_budget_is_tracked_as_before(machine):
    tracker = tracker_on(machine, TrackingMpc(machine), realtime=True)
    assert tracker.fault is None
