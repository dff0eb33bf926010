"""MoveBase against a crawler whose odometry slips: drive, relocalise, correct, drive again.

The tree is written inline (the map update beside one MoveBase); the backend is the scripted
kinematic world with a drive that lands off target by a known slip while its odometry says it
arrived, and the mapper's relocalisation is scripted from that truth (a registration good to a
centimetre, or one that declares the scene degenerate). What is checked is the leaf's own work:
the odometry target it sends, the correction it composes, the map it holds, the drives it repeats.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from task_world import KinematicBackend, ScriptedMapper, SoilLevel

from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.state import measured_state
from earthcut.executive.registry import default_registry
from earthcut.executive.tree import build_tree, parse_tree
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec
from earthcut.model.localisation import BaseCorrection, pose_error
from earthcut.model.yamlfile import parse_yaml

TREE = """
tree:
  root:
    Parallel:
      policy: success_on_selected
      selected: [Move]
      children:
        - UpdateLandscape
        - MoveBase: {name: Move, position_tolerance: 0.1, heading_tolerance: 1.0}
"""

TARGET = BasePose(0.0, 1.1, 0.0, 0.0)


class SlippingBackend(KinematicBackend):
    """Each drive ends ``slips[i]`` away from where its odometry says it went (the odometry is exact)."""

    def __init__(self, machine, slips: list[BaseCorrection]):
        super().__init__(machine, SoilLevel(excess=0.0), machine.mid_stroke())
        self.slips = list(slips)
        self.true_base = self.base  # self.base (what state() reports) is the odometry
        self.drive_time = 0.0

    def drive_base(self, target) -> None:
        super().drive_base(target)
        slip = self.slips.pop(0) if self.slips else BaseCorrection()
        self.true_base = _slipped(self.true_base, self.base, target, slip)
        self.drive_time = self.t


def _slipped(true: BasePose, odo_from: BasePose, odo_to: BasePose, slip: BaseCorrection) -> BasePose:
    """Where a crawler truly at ``true`` ends after odometry went ``odo_from`` -> ``odo_to``, plus ``slip``."""
    step = BaseCorrection.between(odo_from, odo_to)  # the odometry's motion, in the site frame
    frame = BaseCorrection.between(odo_from, true)   # odometry -> truth before the drive
    moved = frame.pose(step.pose(odo_from))
    return BasePose(moved.x + slip.dx, moved.y + slip.dy, moved.z, moved.yaw + slip.dyaw)


@dataclass
class Answer:
    correction: BaseCorrection
    method: str
    reason: str
    rms_m: float = 0.01
    points: int = 5000
    time_s: float = 0.05


class RelocalisingMapper(ScriptedMapper):
    """Relocalisation from the truth, 1 cm off — or 'degenerate' (odometry kept)."""

    def __init__(self, machine, backend: SlippingBackend, degenerate: bool = False):
        super().__init__(machine, backend.world, GridSpec((-6.0, -7.0), 0.5, (28, 36)))
        self.backend = backend
        self.degenerate = degenerate
        self.calls: list[tuple[int, int]] = []
        self.updates: list[float] = []
        self.context: MissionContext | None = None

    def update(self, scans, swept_q=None, time=None, base=None):
        self.updates.append(time)
        return super().update(scans, swept_q, time, base)

    def relocalise(self, before, after):
        self.calls.append((len(before), len(after)))
        if self.degenerate:
            return Answer(BaseCorrection(), "odometry", "degenerate geometry: odometry kept")
        estimate = self.context.base_correction.pose(self.backend.base)  # what the machine believes now
        truth = self.backend.true_base
        off = BasePose(truth.x + 0.01, truth.y, truth.z, truth.yaw)
        return Answer(BaseCorrection.between(estimate, off), "scan_registration", "registered")


def _run(machine, slips, degenerate=False, seconds=40.0):
    py_trees.blackboard.Blackboard.clear()
    registry = default_registry()
    context = MissionContext(machine=machine)
    root = build_tree(parse_tree(parse_yaml(TREE, "tree.yaml"), ("tree",), registry), context, registry).root
    backend = SlippingBackend(machine, slips)
    mapper = RelocalisingMapper(machine, backend, degenerate)
    mapper.context = context
    context.bind(backend, {"mapping": mapper})
    py_trees.blackboard.Blackboard.set("/mission/base_location", TARGET)
    py_trees.blackboard.Blackboard.set("/mission/base_locations", [BasePose(), TARGET])
    root.setup_with_descendants()
    for _ in range(int(seconds * 10)):
        backend.advance(0.1)
        root.tick_once()
        if root.status != Status.RUNNING:
            break
    move = next(n for n in root.iterate() if n.name == "Move")
    return root, backend, mapper, context, move


def test_a_slipped_drive_is_relocalised_and_the_leaves_see_the_true_pose(machine):
    root, backend, mapper, context, move = _run(machine, [BaseCorrection(0.05, -0.04, 0.0, math.radians(0.6))])
    assert root.status == Status.SUCCESS, move.feedback_message
    assert len(backend.drives) == 1 and mapper.calls and all(n > 0 for n in mapper.calls[0])
    distance, heading = pose_error(measured_state(move).base, backend.true_base)
    assert distance == pytest.approx(0.01, abs=1e-6) and heading < 1e-9  # the registration's own 1 cm
    (arrival,) = context.log.arrivals
    # the estimate moved by the slip and the registration's 1 cm: hypot(0.05 + 0.01, 0.04)
    assert arrival.method == "scan_registration" and arrival.correction_m == pytest.approx(0.0721, abs=0.001)
    assert arrival.correction_deg == pytest.approx(0.6, abs=1e-6)


def test_the_map_is_held_from_the_drive_until_relocalised(machine):
    _, backend, mapper, context, _ = _run(machine, [BaseCorrection(0.05, 0.0, 0.0, 0.0)])
    arrival = context.log.arrivals[0]
    held = [t for t in mapper.updates if backend.drive_time + 1e-9 < t < arrival.time - 1e-9]
    assert mapper.updates and not held
    assert any(t > arrival.time for t in mapper.updates) or context.localised


def test_a_crawler_left_off_target_drives_again_from_the_relocalised_pose(machine):
    slips = [BaseCorrection(0.0, -0.35, 0.0, 0.0), BaseCorrection(0.02, 0.0, 0.0, 0.0)]  # 35 cm short, then 2 cm
    root, backend, mapper, context, move = _run(machine, slips)
    assert root.status == Status.SUCCESS, move.feedback_message
    assert len(backend.drives) == 2 and len(context.log.arrivals) == 2
    # the second drive is sent in odometry's frame: odometry believes it is at the target, the truth is 35 cm short
    second = backend.drives[1]
    assert second.y == pytest.approx(TARGET.y + 0.35 - 0.0, abs=0.02)
    assert pose_error(backend.true_base, TARGET)[0] < 0.05


def test_degenerate_geometry_keeps_odometry_and_says_so(machine):
    root, backend, mapper, context, move = _run(machine, [BaseCorrection(0.03, 0.0, 0.0, 0.0)], degenerate=True)
    assert root.status == Status.SUCCESS
    assert context.base_correction == BaseCorrection()
    (arrival,) = context.log.arrivals
    assert arrival.method == "odometry" and "degenerate" in arrival.reason
    assert "odometry" in move.feedback_message


def test_at_the_start_pose_nothing_is_driven_recorded_or_registered(machine):
    py_trees.blackboard.Blackboard.clear()
    registry = default_registry()
    context = MissionContext(machine=machine)
    root = build_tree(parse_tree(parse_yaml(TREE, "tree.yaml"), ("tree",), registry), context, registry).root
    backend = SlippingBackend(machine, [])
    mapper = RelocalisingMapper(machine, backend)
    mapper.context = context
    context.bind(backend, {"mapping": mapper})
    py_trees.blackboard.Blackboard.set("/mission/base_location", BasePose())
    py_trees.blackboard.Blackboard.set("/mission/base_locations", [BasePose(), TARGET])
    root.setup_with_descendants()
    backend.advance(0.1)
    root.tick_once()
    assert root.status == Status.SUCCESS and not backend.drives and not mapper.calls
    assert not context.log.arrivals and np.isclose(backend.t, 0.1)
