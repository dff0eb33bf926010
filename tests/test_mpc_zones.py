"""The MPC keeps the site's zones: soft linearised rows (plugins/mpc/zone_rows.py) in the ``osqp`` QP and the ``cvxpy``
formulation, augmented-Lagrangian rows in ``ilqr_al``, told by the tracker.

The closed-loop checks judge the plant's motion with what ``WithinWorkspace?`` runs every tick
(``bench.mpc.workspace_shortfall``) — the body boxes on a
lattice against each zone (``model.zones.intrusions``) with every box's stopping margin — not with the rows' own sphere
model; the sphere model is checked against a dense lattice of the boxes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import py_trees
import pytest
from py_trees.common import Status

from earthcut.behaviours import keys
from earthcut.bench.mpc import workspace_shortfall
from earthcut.behaviours.context import MissionContext
from earthcut.behaviours.leaf import Leaf
from earthcut.behaviours.reference_tracking import ZONES_PORT, EndTolerance, ReferenceTracker
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.zones import (BuriedService, ExclusionZone, OverheadLine, SiteZones, box_points, clearances,
                                  intrusions)
from earthcut.plugins.mpc.cvxpy_mpc import CvxpyMpc
from earthcut.plugins.mpc.ilqr_al import IlqrAlMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import KinematicPlant, closed_loop
from earthcut.plugins.mpc.result import MpcNote
from earthcut.plugins.mpc.scenarios import (PIT_SQUARE, dig_cycle, digging_load, light_load, pit_below_bucket,
                                            swing_across)
from earthcut.plugins.mpc.zone_rows import PartLattice, ZoneRows, zone_knots
from task_world import KinematicBackend, SoilLevel

SQUARE = PIT_SQUARE


# ----------------------------------------------------------------------------- the sphere model and the rows


def test_the_rows_parts_are_workspace_checks_bound_from_below_and_closely(machine):
    """The rows' points (each box's lattice faces, as spheres of the lattice's slack) give the same bound as
    WithinWorkspace?'s whole lattice, and it lies below a fine lattice's distance by at most that slack."""
    rng = np.random.default_rng(3)
    q = machine.mid_stroke() + rng.uniform(-1, 1, (6, 4)) * np.array([1.5, 0.3, 0.3, 0.2])
    zone = ExclusionZone("z", np.array([[4.0, -2.0], [9.0, -1.0], [8.0, 3.0], [5.0, 2.5]]), -3.0, 0.5)
    line = OverheadLine("l", np.array([[-5.0, -6.0, 7.5], [10.0, 6.0, 8.0]]), 1.0)
    spheres = PartLattice(machine)
    frames = machine.link_transforms(q)
    centres = spheres.points(frames)  # (12, S, 3)
    boxes = machine.body_boxes(q)
    dense, owner, _ = box_points(boxes, step=0.05)  # a fine lattice: its distance is at most 4.4 cm above the true
    checked = {name: distance for name, _, distance, _ in clearances(SiteZones((zone,), (line,)), boxes, 0.0)}
    for shape in (zone, line):
        bound = shape.signed_distances(centres) - spheres.slack
        lattice = shape.distances(dense)
        for b in spheres.boxes:
            near = checked[shape.name][:, b] > 0.05
            assert bound[:, spheres.owner == b].min(axis=1)[near] == pytest.approx(checked[shape.name][near, b])
            mine = bound[:, spheres.owner == b].min(axis=1)
            truth = lattice[:, owner == b].min(axis=1)
            outside = truth > 0.05
            assert np.all(mine[outside] <= truth[outside] + 1e-9), machine.bodies.names[b]
            assert np.all(mine[outside] >= truth[outside] - 0.25), machine.bodies.names[b]  # the lattice's slack


def test_signed_distance_is_negative_inside_a_prism_and_a_tube():
    zone = ExclusionZone("z", SQUARE, -1.0, 2.0)
    assert zone.signed_distances([[5.0, 0.0, 0.0]]) == pytest.approx([-1.0])  # 1 m from the floor and the sides 1.5
    assert zone.signed_distances([[5.0, 0.0, 1.8]]) == pytest.approx([-0.2])
    assert zone.signed_distances([[5.0, 3.5, 0.0]]) == pytest.approx(zone.distances([[5.0, 3.5, 0.0]]))
    assert zone.signed_distances([[5.0, 0.0, 3.0]]) == pytest.approx([1.0])
    line = OverheadLine("l", np.array([[0.0, -5.0, 8.0], [0.0, 5.0, 8.0]]), 2.0)
    assert line.signed_distances([[0.0, 0.0, 7.5]]) == pytest.approx([-1.5])


@pytest.mark.parametrize("kind", ["exclusion", "line", "service"])
def test_a_rows_gradient_predicts_the_clearance_of_a_nearby_configuration(machine, kind):
    q = machine.mid_stroke(0.1)
    tip = machine.kinematics.tip_position(q)
    if kind == "exclusion":
        zones = SiteZones(exclusions=(ExclusionZone("z", SQUARE + [0.0, 4.5], -5.0, 1.0),))
    elif kind == "line":
        zones = SiteZones(lines=(OverheadLine("l", np.array([[-5.0, -3.0, 9.0], [14.0, 4.0, 9.5]]), 1.0),))
    else:
        ground = HeightMap(GridSpec((-10.0, -10.0), 0.5, (40, 60)), np.zeros((40, 60)))
        zones = SiteZones(services=(BuriedService("s", SQUARE + [2.0, 0.0], float(-tip[2] - 1.0), ground),))
    rows = ZoneRows(machine, zones, None, buffer=0.1, activation=50.0)
    knots = np.array([0])
    base = rows.linearise(q[None, :], knots)
    assert np.isfinite(base.lower).all()
    rng = np.random.default_rng(1)
    for _ in range(5):
        dq = rng.normal(size=4) * np.array([0.01, 0.005, 0.005, 0.005])
        moved = rows.linearise((q + dq)[None, :], knots)
        predicted = base.clearance[0, 0] + base.gradient[0, 0] @ dq
        # the margin is taken at q_lin (it moves with the pose too): the worst part's own distance is what is linear
        assert predicted == pytest.approx(moved.clearance[0, 0], abs=0.02)


def test_knots_are_every_stride_and_the_last():
    assert zone_knots(150, 5).tolist() == list(range(5, 151, 5))
    assert zone_knots(12, 5).tolist() == [5, 10, 12]


# ----------------------------------------------------------------------------- closed loop


def test_the_plan_keeps_the_stopping_margin_where_the_reference_does_not(machine):
    """A reference 1.2 m inside the stopping margin of a pit under the arm: tracked as it is, WithinWorkspace? would
    stop the machine; with the zone the plan lifts the arm over it and the margin holds from 0.5 s on (the start is
    inside the margin already: the rows' slack lets the plan climb out)."""
    reference, zones = swing_across(machine), pit_below_bucket(machine, 3.3)
    plain = closed_loop(OsqpMpc(machine), reference, light_load(), 130)
    kept_mpc = OsqpMpc(machine)
    kept_mpc.keep_out(zones, None)
    kept = closed_loop(kept_mpc, reference, light_load(), 130)
    assert kept.ok.all() and plain.ok.all()
    assert workspace_shortfall(machine, zones, plain.q) < -1.0  # at the ticks
    every = kept.sub_q[::2]  # every 20 ms of the plant's 10 ms steps
    later = kept.sub_times[::2] >= 0.5
    assert workspace_shortfall(machine, zones, every[later]) > 0.0
    entered = intrusions(zones, machine.body_boxes(every), 0.0)
    assert not entered  # not a part in the pit at any of them
    # it still swings across (lifted, not stopped), and the swing's end keeps the margin as well: it goes a little
    # farther than the reference's 0.6 rad, away from the pit
    assert reference.q[-1, 0] - np.radians(1.0) < kept.q[-1, 0] < reference.q[-1, 0] + np.radians(6.0)


def test_a_zone_far_from_the_plan_changes_nothing(machine):
    reference = swing_across(machine)
    far = SiteZones(exclusions=(ExclusionZone("far", SQUARE - [30.0, 0.0]),),
                    lines=(OverheadLine("high", np.array([[-20.0, -20.0, 40.0], [20.0, 20.0, 40.0]]), 2.0),))
    mpc = OsqpMpc(machine)
    mpc.keep_out(far, None)
    assert mpc.layout.zones == 2
    kept = closed_loop(mpc, reference, light_load(), 60)
    plain = closed_loop(OsqpMpc(machine), reference, light_load(), 60)
    assert np.abs(kept.q - plain.q).max() < 1e-6
    assert MpcNote.ZONES_NEAR not in mpc.step(6.0, plain.q[-1], light_load()(6.0), reference, 6.0).notes


def test_zones_near_the_plan_are_noted(machine):
    mpc = OsqpMpc(machine)
    mpc.keep_out(pit_below_bucket(machine, 5.0), None)  # the margin kept, within the rows' activation
    reference = swing_across(machine)
    result = mpc.step(0.0, reference.q[0], light_load()(0.0), reference, 0.0)
    assert result.ok and MpcNote.ZONES_NEAR in result.notes


def test_cvxpy_solves_the_same_zone_rows(machine):
    """The reference formulation agrees with the fast build on a problem whose zone rows hold the arm up."""
    reference, zones = swing_across(machine), pit_below_bucket(machine, 3.3)
    tight = OsqpMpc.Config(eps_abs=1e-7, eps_rel=1e-7, max_iter=200_000, check_termination=25, scaling=10)
    osqp = OsqpMpc(machine, tight)
    osqp.keep_out(zones, None)
    plant, load = KinematicPlant(machine, reference.q[0], light_load()), light_load()
    for i in range(10):
        result = osqp.step(0.1 * i, plant.q, load(0.1 * i), reference, 0.1 * i, q_rate=plant.rate)
        plant.hold(result.command, 0.1)
    problem = osqp.last_problem
    assert problem.zones is not None and problem.zones.active > 0
    cvx = CvxpyMpc(machine)
    cvx.keep_out(zones, None)
    answer = cvx.solve(problem)
    assert answer.ok and "zones" in cvx.last_formulation.constraints
    assert np.abs(answer.command - result.command).max() / machine.hydraulics.velocity_max.min() < 2e-3


def test_no_zones_keep_the_layout_of_before(machine):
    mpc = OsqpMpc(machine)
    n_var, n_con = mpc.layout.n_var, mpc.layout.n_con
    mpc.keep_out(SiteZones(), None)
    assert (mpc.layout.n_var, mpc.layout.n_con) == (n_var, n_con)
    mpc.keep_out(pit_below_bucket(machine, 3.3), None)
    knots = len(mpc.builder.zone_knots)
    assert (mpc.layout.n_var, mpc.layout.n_con) == (n_var + knots, n_con + 2 * knots)
    mpc.keep_out(None, None)
    assert (mpc.layout.n_var, mpc.layout.n_con) == (n_var, n_con)


# ----------------------------------------------------------------------------- ilqr_al


def test_ilqr_al_keeps_the_stopping_margin_where_the_reference_does_not(machine):
    """The same pit as for osqp: ilqr_al told the zone climbs out of the margin within 0.5 s and keeps it while it
    swings across; not told, it tracks the reference 1.2 m inside."""
    reference, zones = swing_across(machine), pit_below_bucket(machine, 3.3)
    mpc = IlqrAlMpc(machine)
    mpc.keep_out(zones, None)
    kept = closed_loop(mpc, reference, light_load(), 120)
    assert kept.ok.all() and MpcNote.ZONES_NEAR in mpc.step(6.0, kept.q[60], light_load()(6.0), reference, 6.0).notes
    later = kept.sub_q[kept.sub_times >= 0.5][::4]  # every 40 ms (the plant's steps are 10 ms)
    assert workspace_shortfall(machine, zones, later) > 0.0  # (so not a part in the pit either)
    assert reference.q[-1, 0] - np.radians(1.0) < kept.q[-1, 0] < reference.q[-1, 0] + np.radians(6.0)
    rows = mpc.last_problem.zones
    assert rows is not None and rows.knots.tolist() == mpc.builder.zone_knots.tolist()


def test_ilqr_al_without_zones_plans_as_if_never_told(machine):
    """No zones (None, none at all, or told and then untold) give the very controls of a plugin never told: the tick
    is the one of before, bit for bit; zones far from the plan leave every row out and change nothing either."""
    reference, load = dig_cycle(cycles=1), digging_load(cycles=1)
    plain = closed_loop(IlqrAlMpc(machine), reference, load, 12)
    far = SiteZones(exclusions=(ExclusionZone("far", SQUARE - [30.0, 0.0]),))
    for zones in (None, SiteZones(), far):
        mpc = IlqrAlMpc(machine)
        mpc.keep_out(pit_below_bucket(machine, 3.3), None)
        mpc.keep_out(zones, None)
        told = closed_loop(mpc, reference, load, 12)
        assert np.array_equal(told.command, plain.command) and np.array_equal(told.q, plain.q)
        assert (mpc.last_problem.zones is None) == (zones is not far)


def test_ilqr_al_notes_zones_near_the_plan(machine):
    reference = swing_across(machine)
    mpc = IlqrAlMpc(machine)
    result = mpc.step(0.0, reference.q[0], light_load()(0.0), reference, 0.0)
    assert result.ok and MpcNote.ZONES_NEAR not in result.notes
    mpc.keep_out(pit_below_bucket(machine, 5.0), None)  # the margin kept, within the rows' activation
    result = mpc.step(0.1, reference.q[0], light_load()(0.1), reference, 0.1)
    assert result.ok and MpcNote.ZONES_NEAR in result.notes and mpc.last_problem.zones.active > 0


# ----------------------------------------------------------------------------- the tracker tells the MPC


class Tracking(Leaf):
    """A leaf with the tracking leaves' zones port, lending the tracker its context."""

    summary = "test leaf"
    INPUT_PORTS = {"zones": ZONES_PORT}

    def update(self) -> Status:
        return Status.SUCCESS


class Recording(OsqpMpc):
    def keep_out(self, zones, base) -> None:
        self.told = (zones, base)
        super().keep_out(zones, base)


def test_the_tracker_tells_the_mpc_the_blackboards_zones_and_the_base(machine):
    py_trees.blackboard.Blackboard.clear()
    zones = pit_below_bucket(machine, 3.3)
    py_trees.blackboard.Blackboard.set(keys.ZONES, zones)
    backend = KinematicBackend(machine, SoilLevel(0.0), machine.mid_stroke())
    context = MissionContext(machine=machine)
    mpc = Recording(machine)
    context.bind(backend, {"mpc": mpc})
    leaf = Tracking(context=context)
    leaf.setup()
    tracker = ReferenceTracker(leaf, swing_across(machine), 0.0, EndTolerance())
    state = dataclasses.replace(backend.state(), base=BasePose(1.0, 2.0, 0.0, 0.3))
    tracker.step(state)
    assert mpc.told[0] is zones and mpc.told[1] == state.base
    assert mpc.layout.zones == 1
