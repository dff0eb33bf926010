"""`WithinWorkspace?` against the site's zones on a synthetic machine state (no simulation), and the planner's choice
of the swing to the dump with a zone on one side."""

from __future__ import annotations

import math

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from executive_fakes import FakeBackend, fake_backend

from earthcut.behaviours import keys
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.errors import TaskError, code_in
from earthcut.behaviours.workspace import WithinWorkspace
from earthcut.model.frames import BasePose
from earthcut.model.machine import load_machine
from earthcut.model.messages import MachineState
from earthcut.model.stopping import stopping_margins
from earthcut.model.zones import TICK_STEP, ExclusionZone, OverheadLine, SiteZones
from earthcut.plugins.planning.zone_swing import choose_swing, path_blocker, swing_blocker

SLACK = TICK_STEP * math.sqrt(3) / 2  # the lattice's slack at the tick's spacing, at most


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


class Posed(FakeBackend):
    """A fake backend that reports one configuration."""

    q = np.zeros(4)

    def state(self) -> MachineState:
        return MachineState(self.t, self.q.copy(), np.zeros(4), np.zeros((4, 2)), BasePose())


def tick(machine, q, zones, **config):
    backend = fake_backend(machine)
    backend.__class__ = Posed
    backend.q = np.asarray(q, dtype=float)
    context = MissionContext(machine=machine)
    context.bind(backend)
    py_trees.blackboard.Blackboard.set(keys.ZONES, zones)
    leaf = WithinWorkspace(config=WithinWorkspace.Config(**config), context=context)
    leaf.tick_once()
    return leaf, backend


def wall_ahead(machine, q, gap):
    """A zone (the whole column) from ``gap`` beyond the farthest box-plus-margin ahead of the machine (site +x)."""
    boxes = machine.body_boxes(q)
    _, hi = boxes.bounds()
    x0 = float((hi[:, 0] + stopping_margins(machine, q, boxes=boxes)).max()) + gap
    return SiteZones(exclusions=(ExclusionZone("trench", np.array([[x0, -5], [x0 + 3, -5], [x0 + 3, 5], [x0, 5.0]])),))


def test_a_body_box_in_a_zone_fails_with_the_code_and_neutral_valves(machine):
    q = machine.mid_stroke()
    boxes = machine.body_boxes(q)
    bucket = list(boxes.names).index("bucket")
    _, hi = boxes.bounds()
    x0 = float(hi[bucket, 0]) - 0.3  # the zone begins inside the bucket's box
    zones = SiteZones(exclusions=(ExclusionZone("trench", np.array([[x0, -5], [x0 + 3, -5], [x0 + 3, 5], [x0, 5.0]])),))
    leaf, backend = tick(machine, q, zones)
    assert leaf.status == Status.FAILURE
    assert code_in(leaf.feedback_message) == TaskError.ZONE_ENTERED
    assert "bucket in exclusion zone 'trench'" in leaf.feedback_message
    assert backend.calls[-1] == "command"  # valves neutral before the failure is reported


def test_within_the_stopping_margin_fails_and_just_outside_it_passes(machine):
    q = machine.mid_stroke()
    inside, _ = tick(machine, q, wall_ahead(machine, q, -0.3))
    assert inside.status == Status.FAILURE and code_in(inside.feedback_message) == TaskError.ZONE_ENTERED
    assert "m from exclusion zone 'trench', within its stopping margin" in inside.feedback_message
    outside, _ = tick(machine, q, wall_ahead(machine, q, SLACK + 0.05))
    assert outside.status == Status.SUCCESS, outside.feedback_message
    # the margin is the stopping time's: with none, the same zone 0.3 m inside the margin is no entry
    relaxed, _ = tick(machine, q, wall_ahead(machine, q, -0.3), stopping_time=0.0)
    assert relaxed.status == Status.SUCCESS


def test_an_overhead_line_close_over_the_arm_fails_and_names_the_line(machine):
    q = machine.mid_stroke()
    top = float(machine.body_boxes(q).bounds()[1][:, 2].max())
    line = OverheadLine("11 kV", np.array([[-20.0, 0.0, top + 2.0], [20.0, 0.0, top + 2.0]]), 1.5)
    leaf, _ = tick(machine, q, SiteZones(lines=(line,)))
    assert leaf.status == Status.FAILURE and "overhead line '11 kV'" in leaf.feedback_message
    far = OverheadLine("11 kV", np.array([[-20.0, 0.0, top + 12.0], [20.0, 0.0, top + 12.0]]), 1.5)
    assert tick(machine, q, SiteZones(lines=(far,)))[0].status == Status.SUCCESS


def test_no_zones_on_the_blackboard_is_no_zone_check(machine):
    leaf, _ = tick(machine, machine.mid_stroke(), SiteZones())
    assert leaf.status == Status.SUCCESS


# ----------------------------------------------------------------------------- the planner's swing choice


def test_the_swing_to_the_dump_goes_the_other_way_round_a_zone_on_the_direct_side(machine):
    base = BasePose()
    cut = machine.mid_stroke(0.0)
    dump = machine.mid_stroke(math.radians(-150.0))
    # a zone at -75 deg, 7 m out: on the direct swing from 0 to -150 deg (the bucket's stopping distance at full
    # swing speed is some 4 m: the zone is that far from the arm at the cut and at the dump)
    c, s = math.cos(math.radians(-75)), math.sin(math.radians(-75))
    zone = ExclusionZone("skip", np.array([[7 * c - 1, 7 * s - 1], [7 * c + 1, 7 * s - 1], [7 * c + 1, 7 * s + 1],
                                            [7 * c - 1, 7 * s + 1]]))
    assert swing_blocker(machine, [zone], base, cut, dump) == "skip"
    swing, blocker = choose_swing(machine, [zone], base, cut, dump)
    assert blocker is None and swing == pytest.approx(math.radians(210.0))  # anticlockwise, the long way
    # no zone in the way: the direct swing
    assert choose_swing(machine, [], base, cut, dump) == (pytest.approx(dump[0]), None)
    # a second zone the other way (at +105 deg): blocked both ways
    c, s = math.cos(math.radians(105)), math.sin(math.radians(105))
    other = ExclusionZone("shed", np.array([[7 * c - 1, 7 * s - 1], [7 * c + 1, 7 * s - 1], [7 * c + 1, 7 * s + 1],
                                            [7 * c - 1, 7 * s + 1]]))
    assert choose_swing(machine, [zone, other], base, cut, dump) == (None, "skip")


def test_an_a_star_path_that_reaches_over_a_zone_between_clear_ends_is_found(machine):
    """The swing check sees the path's ends only: a lift that stretches the arm out over a zone on its way between
    two tucked shapes is clear to it; the path check finds the zone at that knot. The zone starts 3 m beyond where
    forward kinematics (not the check) puts the stretched bucket's tip, 11.06 m out at swing 0: within the bucket's
    stopping distance at that pose (some 4 m), beyond the tucked arm's."""
    base = BasePose()
    tucked = np.array([0.0, machine.length_min[0], machine.length_max[1], machine.length_min[2]])
    stretched = np.array([0.0, 0.5 * (machine.length_min[0] + machine.length_max[0]), machine.length_min[1],
                          machine.length_min[2]])
    tip = machine.kinematics.planar(stretched[None]).tip[0]
    assert tip[0] > 10.5  # the stretched tip; the tucked one is within a metre of the swing axis
    near, far = tip[0] + 3.0, tip[0] + 5.0
    zone = ExclusionZone("trench box", np.array([[near, -1.0], [far, -1.0], [far, 1.0], [near, 1.0]]))
    path = np.array([tucked, stretched, tucked])
    assert swing_blocker(machine, [zone], base, tucked, tucked) is None
    assert path_blocker(machine, [zone], base, path) == ("trench box", 1)
    assert path_blocker(machine, [zone], base, path[[0, 2]]) is None
    assert path_blocker(machine, [], base, path) is None


def test_a_path_of_two_far_apart_knots_is_checked_all_along_its_swing(machine):
    """Knots 150 deg apart with the zone half-way (the swing test's zone): densified, the path meets it."""
    base = BasePose()
    cut, dump = machine.mid_stroke(0.0), machine.mid_stroke(math.radians(-150.0))
    c, s = math.cos(math.radians(-75)), math.sin(math.radians(-75))
    zone = ExclusionZone("skip", np.array([[7 * c - 1, 7 * s - 1], [7 * c + 1, 7 * s - 1], [7 * c + 1, 7 * s + 1],
                                            [7 * c - 1, 7 * s + 1]]))
    found = path_blocker(machine, [zone], base, np.array([cut, dump]))
    assert found == ("skip", 0)
    the_long_way = dump.copy()
    the_long_way[0] = math.radians(210.0)
    assert path_blocker(machine, [zone], base, np.array([cut, the_long_way])) is None
