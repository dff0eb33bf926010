"""``AreaClear?``'s truth table on a fake backend with an injected clock and synthetic scans: a person holds the guarded
task (valves neutral, 715, the child kept RUNNING and not ticked), a confirmation given while they are there does not
count, the hold ends only after ``clear_s`` clear *and* a confirmation, and the held time is counted for the phases."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from executive_fakes import FakeBackend, fake_backend

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.errors import TaskError, code_in
from earthcut.behaviours.flow import ConditionGuard
from earthcut.behaviours.intrusion import AreaClear
from earthcut.model.frames import BasePose, Transform
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.messages import LidarScan, MachineState

CARRY = (3.39, 4.153, 2.825)
GRID = GridSpec.covering((-30.0, 30.0), (-30.0, 30.0), 0.2)


class Posed(FakeBackend):
    """A fake backend standing in a carry pose, recording the velocities it is commanded."""

    q = np.array([0.0, *CARRY])
    sent: list

    def state(self) -> MachineState:
        return MachineState(self.t, self.q.copy(), np.zeros(4), np.zeros((4, 2)), BasePose())

    def command(self, command) -> None:
        self.sent.append(np.asarray(command.velocities, dtype=float))


class Counting(py_trees.behaviour.Behaviour):
    """The guarded task: RUNNING, counting its ticks."""

    def __init__(self):
        super().__init__("Task")
        self.ticks = 0

    def update(self) -> Status:
        self.ticks += 1
        return Status.RUNNING


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def scene(rng, person: bool) -> list[LidarScan]:
    xy = rng.uniform(-20, 20, (8000, 2))
    points = np.column_stack([xy, 0.02 * rng.standard_normal(len(xy))])
    if person:
        body = np.array([9.0, 3.0, 0.9]) + rng.uniform(-1, 1, (250, 3)) * [0.3, 0.3, 0.9]
        points = np.concatenate([points, body])
    return [LidarScan("cabin_lidar", 0.0, points, Transform(np.eye(3), np.zeros(3)), np.zeros(4))]


def watching(machine, config: AreaClear.Config) -> tuple[Posed, MissionContext, AreaClear]:
    """The leaf on a posed fake backend over level mapped ground."""
    backend = fake_backend(machine)
    backend.__class__ = Posed
    backend.sent = []
    context = MissionContext(machine=machine)
    context.bind(backend)
    py_trees.blackboard.Blackboard.set(keys.ELEVATION_MAP, HeightMap(GRID, np.zeros(GRID.shape)))
    return backend, context, AreaClear(config=config, context=context)


def test_a_person_holds_the_task_until_clear_and_confirmed(machine):
    backend, context, leaf = watching(machine, AreaClear.Config(clear_s=3.0))
    task = Counting()
    guard = ConditionGuard("SafetyGuard", task, [leaf])
    bb = py_trees.blackboard.Blackboard
    rng = np.random.default_rng(0)

    def tick(person: bool, confirmations: int = 0) -> None:
        backend.t += 0.1
        bb.set(keys.MACHINE_ESTIMATE, backend.state())
        bb.set(keys.LIDAR_SCANS, scene(rng, person))
        bb.set(keys.OPERATOR_CONFIRMATIONS, confirmations)
        guard.tick_once()

    for _ in range(3):
        tick(False)
    assert leaf.status == Status.SUCCESS and leaf.feedback_message == "area clear" and task.ticks == 3
    tick(True)
    tick(True)
    assert leaf.status == Status.SUCCESS and task.ticks == 5  # not yet: it must persist over 3 scans
    backend.sent.clear()
    tick(True)
    assert leaf.status == Status.RUNNING and guard.status == Status.RUNNING
    assert code_in(leaf.feedback_message) == TaskError.OBSTACLE_IN_ENVELOPE, leaf.feedback_message
    assert backend.sent and not np.any(backend.sent[-1])  # valves neutral in the tick that saw it
    assert task.ticks == 5 and task.status == Status.RUNNING  # held: kept as it was, not ticked
    record = context.log.intrusions[0]
    assert record["code"] == 715 and np.hypot(record["position"][0] - 9.0, record["position"][1] - 3.0) < 0.3
    held_from = backend.t
    for _ in range(5):
        tick(True, confirmations=1)  # an operator confirms while the person is still there: it does not count
    for _ in range(31):  # clear from the first of these: 3.0 s on the 31st
        tick(False, confirmations=1)
        assert leaf.status == Status.RUNNING and task.ticks == 5
    assert "waiting for an operator's confirmation" in leaf.feedback_message
    for _ in range(5):
        tick(False, confirmations=1)
        assert leaf.status == Status.RUNNING and task.ticks == 5  # clear long enough, still no new confirmation
    assert all(not np.any(v) for v in backend.sent)  # neutral all along the hold
    tick(False, confirmations=2)
    assert leaf.status == Status.SUCCESS and task.ticks == 6  # resumed where it was
    assert record["resumed_by"] == "confirmed" and record["end_s"] == pytest.approx(backend.t)
    assert context.held_s == pytest.approx(backend.t - held_from, abs=0.11)


def test_without_confirmation_required_it_resumes_after_the_clear_time(machine):
    backend, _, leaf = watching(machine, AreaClear.Config(clear_s=1.0, confirm=False))
    bb = py_trees.blackboard.Blackboard
    rng = np.random.default_rng(1)
    statuses = []
    for k in range(20):
        backend.t += 0.1
        bb.set(keys.MACHINE_ESTIMATE, backend.state())
        bb.set(keys.LIDAR_SCANS, scene(rng, person=k < 5))
        leaf.tick_once()
        statuses.append(leaf.status)
    assert statuses[:2] == [Status.SUCCESS] * 2 and statuses[2] == Status.RUNNING
    first_clear = statuses.index(Status.SUCCESS, 2)
    assert first_clear == 5 + 10  # clear from the 6th tick on, 1 s of it
