"""No silent garbage from the model and the planner: inputs they cannot answer for get a reason, not a number.

Each test feeds one kind of garbage — a cylinder length past its stroke, NaN or infinite
values, a NaN dump site — and asserts the reason given, plus that good inputs beside the
bad ones are answered as before (the check refuses only what it should).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.dump_area import DumpArea
from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec, HeightMap
from earthcut.model.kinematics import (IK_NON_FINITE, IK_OK, IK_REASONS, STROKE_TOLERANCE, StrokeError,
                                       UnreachableError)
from earthcut.model.terrain import PlaneTerrain
from earthcut.model.units import BAR
from earthcut.plugins.planning import Outcome
from earthcut.plugins.planning.planner import ExcavationPlanner, input_problem

GRID = GridSpec.covering((-8.0, 14.0), (-9.0, 9.0), 0.2)


# ---------------------------------------------------------------------- joint_angles outside the strokes


@pytest.mark.parametrize("cylinder, name", [(1, "boom"), (2, "stick"), (3, "bucket")])
@pytest.mark.parametrize("side", [-1.0, 1.0])
def test_joint_angles_refuse_a_length_outside_the_stroke(machine, cylinder, name, side):
    """1 m past either end of any stroke: a StrokeError naming the cylinder, its length and its stroke."""
    kin = machine.kinematics
    q = machine.mid_stroke()
    end = machine.length_max if side > 0 else machine.length_min
    q[cylinder] = end[cylinder - 1] + side * 1.0
    with pytest.raises(StrokeError) as caught:
        kin.joint_angles(q)
    text = str(caught.value)
    assert text.startswith(f"{name} cylinder length {q[cylinder]:.3f} m is {'above' if side > 0 else 'below'}")
    assert f"[{machine.length_min[cylinder - 1]:.3f}, {machine.length_max[cylinder - 1]:.3f}] m" in text


def test_joint_angles_accept_the_stroke_ends_within_the_tolerance(machine):
    """Noise at an end stop (half the tolerance past it) is answered; twice the tolerance is not."""
    kin = machine.kinematics
    q = np.concatenate([[0.3], machine.length_max + 0.5 * STROKE_TOLERANCE])
    theta = kin.joint_angles(q)
    assert np.all(np.isfinite(theta)) and theta[0] == 0.3
    with pytest.raises(StrokeError, match="above its stroke"):
        kin.joint_angles(np.concatenate([[0.3], machine.length_max + 2.0 * STROKE_TOLERANCE]))


def test_joint_angles_refuse_non_finite_configurations_and_name_the_row(machine):
    kin = machine.kinematics
    batch = np.tile(machine.mid_stroke(), (3, 1))
    batch[2, 2] = np.nan
    with pytest.raises(StrokeError, match=r"configuration \[.*nan.*\] is not finite"):
        kin.joint_angles(batch)
    assert kin.stroke_problem(batch[:2]) is None  # the good rows alone are fine


def test_a_batch_with_one_bad_row_is_refused_whole(machine):
    """Callers that need the good rows use stroke_problem/within_strokes first, or check=False."""
    kin = machine.kinematics
    batch = np.tile(machine.mid_stroke(), (4, 1))
    batch[3, 1] = machine.length_min[0] - 0.5
    assert "boom cylinder length 1.950 m is below" in kin.stroke_problem(batch)
    with pytest.raises(StrokeError):
        kin.joint_angles(batch)
    unchecked = kin.joint_angles(batch, check=False)  # the planners' bulk path: rows masked by the caller
    np.testing.assert_allclose(unchecked[:3], kin.joint_angles(batch[:3]))


# ---------------------------------------------------------------------- ik() on NaN and inf


@pytest.mark.parametrize("argument", ["r", "z", "bucket_angle", "swing"])
@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_ik_reports_non_finite_input_as_such(machine, argument, value):
    """A NaN or inf argument gets its own code and reason, not "bucket cylinder would leave its stroke"."""
    kin = machine.kinematics
    args = {"r": 7.0, "z": 1.0, "bucket_angle": math.radians(-90.0), "swing": 0.2}
    assert kin.ik(**args).ok  # the pose itself is reachable
    args[argument] = value
    result = kin.ik(**args)
    assert int(result.code) == IK_NON_FINITE and result.reasons() == ["non-finite input"]
    assert np.isnan(result.q).all()
    with pytest.raises(UnreachableError, match="non-finite input"):
        kin.ik_one(args["r"], args["z"], args["bucket_angle"], args["swing"])


def test_ik_batches_keep_the_good_poses_beside_a_nan(machine):
    kin = machine.kinematics
    r = np.array([7.0, np.nan, 6.0, 30.0])
    result = kin.ik(r, 1.0, math.radians(-90.0))
    assert [IK_REASONS[int(c)] for c in result.code] == ["reachable", "non-finite input", "reachable",
                                                         "bucket pin out of the boom and stick's reach"]
    assert result.code[0] == IK_OK
    np.testing.assert_allclose(kin.planar(result.q[[0, 2]]).tip, [[7.0, 1.0], [6.0, 1.0]], atol=1e-9)


# ---------------------------------------------------------------------- saturate() on NaN velocities


def test_saturate_sends_a_non_finite_demand_to_neutral_and_says_so(machine):
    hyd = machine.hydraulics
    pressures = np.full((4, 2), 150 * BAR)
    for bad in (np.nan, np.inf, -np.inf):
        demand = np.array([0.1, bad, 0.05, -0.1])
        velocity, scale = hyd.saturate(demand, pressures)
        assert np.array_equal(velocity, np.zeros(4)) and float(scale) == 0.0  # neutral, not NaN passed on
        result = hyd.saturation(demand, pressures)
        assert bool(result.refused) and result.reason == "non-finite velocity demand: neutral"


def test_saturate_refuses_only_the_bad_rows_of_a_batch(machine):
    hyd = machine.hydraulics
    pressures = np.full((4, 2), 250 * BAR)
    good = 0.9 * hyd.velocity_max  # over the power limit at 250 bar: scaled down
    batch = np.stack([good, np.array([np.nan, 0.0, 0.0, 0.0]), -good])
    result = hyd.saturation(batch, pressures)
    assert result.refused.tolist() == [False, True, False]
    for row in (0, 2):  # the same answer as for the row on its own
        alone, alone_scale = hyd.saturate(batch[row], pressures)
        np.testing.assert_array_equal(result.velocity[row], alone)
        assert result.scale[row] == alone_scale < 1.0
    assert np.array_equal(result.velocity[1], np.zeros(4)) and result.scale[1] == 0.0


def test_saturate_refuses_a_demand_whose_power_cannot_be_checked(machine):
    """A NaN pressure (a dead sensor) leaves the power limit unknown: neutral too, with that reason."""
    hyd = machine.hydraulics
    pressures = np.full((4, 2), 150 * BAR)
    pressures[2, 0] = np.nan
    result = hyd.saturation(np.array([0.0, 0.1, 0.1, 0.0]), pressures)
    assert np.array_equal(result.velocity, np.zeros(4)) and float(result.scale) == 0.0
    assert result.reason == "non-finite pressures (the power limit cannot be checked): neutral"


# ---------------------------------------------------------------------- the planner on a NaN dump site


@pytest.fixture(scope="module")
def planner(machine) -> ExcavationPlanner:
    return ExcavationPlanner(machine)


def _args(machine, dump):
    """A flat site 0.5 m above a flat target, the arm up toward the dump side (as the dig-cycle tests plan)."""
    current = HeightMap(GRID, np.zeros(GRID.shape), np.full(GRID.shape, 1e-4))
    target = PlaneTerrain(kind="plane", height=-0.5)
    start = machine.kinematics.ik_one(6.0, 4.0, np.radians(-160.0), float(np.arctan2(6.5, 0.0)))
    return current, target, BasePose(), 0.0, start, dump


@pytest.mark.parametrize("dump, reason", [
    ((np.nan, 6.5), "dump site [nan, 6.5] is not a finite (x, y) or (x, y, z) point"),
    ((0.0, 6.5, np.inf), "dump site [0.0, 6.5, inf] is not a finite (x, y) or (x, y, z) point"),
    ((0.0,), "dump site [0.0] is not a finite (x, y) or (x, y, z) point"),
])
def test_a_nan_dump_site_is_an_invalid_input_outcome_not_an_index_error(machine, planner, dump, reason):
    plan = planner.plan_cycle(*_args(machine, dump))
    assert plan.outcome == Outcome.INVALID_INPUT and not plan.ok
    assert plan.message == reason


def test_a_dump_area_with_a_nan_vertex_is_an_invalid_input(machine, planner):
    area = DumpArea.disc(0.0, 6.5, 1.5, 3.0, 1.5)
    outline = area.outline.copy()
    outline[5, 1] = np.nan
    plan = planner.plan_cycle(*_args(machine, DumpArea(outline, 3.0, 1.5)))
    assert plan.outcome == Outcome.INVALID_INPUT
    assert plan.message == "dump area outline of shape (72, 2) is not 3 or more finite (x, y) vertices"
    assert input_problem(_args(machine, area)[0], BasePose(), 0.0, area) is None  # the disc itself is fine


def test_other_non_finite_arguments_are_invalid_inputs_with_their_reason(machine, planner):
    current, target, base, swing, start, dump = _args(machine, (0.0, 6.5))
    assert input_problem(current, base, swing, dump) is None
    cases = [
        ((current, target, BasePose(x=np.nan), swing, start, dump), "base pose (nan, 0.0, 0.0, 0.0, 0.0, 0.0)"),
        ((current, target, base, np.nan, start, dump), "swing nan is not a finite angle"),
        ((HeightMap(GRID, np.full(GRID.shape, np.inf)), target, base, swing, start, dump),
         "the map has infinite heights"),
        ((HeightMap(GRID, np.zeros((3, 3))), target, base, swing, start, dump),
         "map heights of shape (3, 3) on a grid of shape"),
    ]
    for args, reason in cases:
        plan = planner.plan_cycle(*args)
        assert plan.outcome == Outcome.INVALID_INPUT and plan.message.startswith(reason), plan.message
    start_nan = start.copy()
    start_nan[2] = np.nan
    plan = planner.plan_cycle(current, target, base, swing, start_nan, dump)
    assert plan.outcome == Outcome.INVALID_START and "is not 4 finite values" in plan.message
