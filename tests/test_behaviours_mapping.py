"""The map leaves on the real simulator and mapping plugin, with the tree written inline."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status
from pydantic import TypeAdapter

from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.scenarios import flat_site
from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.mapping import UpdateLandscape, WithinTipGradingThreshold, WithinTolerance
from earthcut.behaviours.safety import SensorsFresh
from earthcut.model.messages import ActuatorCommand
from earthcut.model.terrain import TerrainSpec
from earthcut.plugins.mapping.kalman_grid import KalmanGridMapper

ROI = np.array([[5.0, -3.0], [7.0, -3.0], [7.0, -1.0], [5.0, -1.0]])  # in view of both LiDARs, beside the bucket


def plane(height: float):
    return TypeAdapter(TerrainSpec).validate_python({"kind": "plane", "height": height})


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


@pytest.fixture(scope="module")
def mapped(machine):
    """Two seconds of both LiDARs on level ground, through UpdateLandscape at 5 Hz, the cabin swinging slowly.

    (At rest the rings of a spinning LiDAR leave the same gaps revolution after revolution: the map
    fills in as the sensors move, as it does while a machine works.)"""
    py_trees.blackboard.Blackboard.clear()
    backend = SimBackend(machine, flat_site(cell=0.1), {"camera": {"enabled": False}}, seed=1)
    mapper = KalmanGridMapper(machine, KalmanGridMapper.Config(x_range=(-6, 14), y_range=(-8, 8)))
    context = MissionContext(machine=machine)
    context.bind(backend, {"mapping": mapper})
    leaf = UpdateLandscape(context=context)
    backend.start()
    feedback = []
    for _ in range(20):
        backend.command(ActuatorCommand(backend.now(), np.array([0.1, 0.0, 0.0, 0.0]), hold=0.2))
        backend.advance(0.1)
        leaf.tick_once()
        assert leaf.status == Status.RUNNING
        feedback.append(leaf.feedback_message)
    backend.stop()
    published = {key: py_trees.blackboard.Blackboard.get(key) for key in (keys.ELEVATION_MAP, keys.LAST_SCAN_TIME)}
    return context, leaf, mapper, feedback, published


def condition(cls, context, **config):
    leaf = cls(config=cls.Config(**config), context=context)
    leaf.tick_once()
    return leaf


def test_update_landscape_runs_the_filter_at_its_rate_and_publishes_the_map(mapped):
    context, leaf, mapper, feedback, published = mapped
    assert leaf.updates == 10  # 2 s at 5 Hz
    assert feedback[-1].startswith("map at 1.9 s:") and "points fused" in feedback[-1]  # first update at 0.1 s
    np.testing.assert_array_equal(published[keys.ELEVATION_MAP].heights, mapper.estimate().heights)
    times = published[keys.LAST_SCAN_TIME]
    assert set(times) == {"cabin_lidar", "boom_lidar"} and min(times.values()) >= 1.8


@pytest.mark.parametrize("target, tolerance, expected", [(0.0, 0.10, Status.SUCCESS), (-0.5, 0.10, Status.FAILURE),
                                                          (0.3, 0.10, Status.FAILURE)])
def test_within_tolerance(mapped, target, tolerance, expected):
    context = mapped[0]
    py_trees.blackboard.Blackboard.set(keys.TARGET, plane(target))
    py_trees.blackboard.Blackboard.set(keys.ROI, ROI)
    leaf = condition(WithinTolerance, context, tolerance=tolerance)
    assert leaf.status == expected, leaf.feedback_message
    assert "of the ROI within" in leaf.feedback_message and "100% seen" in leaf.feedback_message


@pytest.mark.parametrize("target, threshold, expected", [
    (-0.5, 0.3, Status.FAILURE),  # 50 cm of soil left: still normal digging
    (-0.5, 0.6, Status.SUCCESS),  # within the threshold: tip grading
    (0.3, 0.5, Status.SUCCESS),  # ground below the target: over-cut does not block tip grading
])
def test_within_tip_grading_threshold(mapped, target, threshold, expected):
    context = mapped[0]
    py_trees.blackboard.Blackboard.set(keys.TARGET, plane(target))
    py_trees.blackboard.Blackboard.set(keys.ROI, ROI)
    leaf = condition(WithinTipGradingThreshold, context, threshold=threshold)
    assert leaf.status == expected, leaf.feedback_message


def test_conditions_fail_while_the_roi_is_unseen(machine):
    mapper = KalmanGridMapper(machine)
    context = MissionContext(machine=machine, plugins={"mapping": mapper})
    py_trees.blackboard.Blackboard.set(keys.TARGET, plane(0.0))
    py_trees.blackboard.Blackboard.set(keys.ROI, ROI)
    leaf = condition(WithinTolerance, context, tolerance=0.1)
    assert leaf.status == Status.FAILURE and leaf.feedback_message == "the map has not seen the ROI yet"


class Clock:
    """Just enough of a backend for SensorsFresh: an injected machine clock."""

    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t


def test_sensors_fresh_fails_when_a_lidar_falls_silent():
    clock = Clock()
    context = MissionContext(backend=clock)  # type: ignore[arg-type]
    leaf = SensorsFresh(config=SensorsFresh.Config(max_age=0.5), context=context)
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS and leaf.feedback_message == "waiting for the first LiDAR scans"
    clock.t = 0.6  # grace over, nothing ever arrived
    leaf.tick_once()
    assert leaf.status == Status.FAILURE and "cabin_lidar never" in leaf.feedback_message
    py_trees.blackboard.Blackboard.set(keys.LAST_SCAN_TIME, {"cabin_lidar": 0.55, "boom_lidar": 0.58})
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS
    clock.t = 1.10  # the boom LiDAR stops; the cabin LiDAR goes on
    py_trees.blackboard.Blackboard.set(keys.LAST_SCAN_TIME, {"cabin_lidar": 1.05, "boom_lidar": 0.58})
    leaf.tick_once()
    assert leaf.status == Status.FAILURE
    assert leaf.feedback_message == "stale LiDAR: boom_lidar 0.52 s (limit 0.5 s)"


def test_sensors_fresh_checks_only_the_lidars_it_is_given():
    clock = Clock()
    context = MissionContext(backend=clock)  # type: ignore[arg-type]
    leaf = SensorsFresh(config=SensorsFresh.Config(max_age=0.5, sensors=("cabin_lidar",)), context=context)
    py_trees.blackboard.Blackboard.set(keys.LAST_SCAN_TIME, {"cabin_lidar": 0.9})
    clock.t = 1.0
    leaf.tick_once()
    assert leaf.status == Status.SUCCESS  # the boom LiDAR is not required here
