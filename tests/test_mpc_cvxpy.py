"""The ``cvxpy`` plugin, the reference formulation, solves the ``osqp`` plugin's problem: the same commands."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pydantic
import pytest

from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.cvxpy_mpc import CvxpyMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import KinematicPlant
from earthcut.plugins.mpc.result import MpcError

TIGHT_OSQP = dict(eps_abs=1e-7, eps_rel=1e-7, max_iter=200_000, check_termination=25, scaling=10)
#: agreement of the first-step commands, as a fraction of each velocity limit
TOLERANCE = 1e-3


def osqp_problem(machine, reference, load, ticks: int):
    """The problem the ``osqp`` plugin solved at its last of ``ticks`` closed-loop ticks (from a prediction)."""
    plugin = OsqpMpc(machine, OsqpMpc.Config(**TIGHT_OSQP))
    plant = KinematicPlant(machine, reference.q[0], load)
    for i in range(ticks):
        t = 0.1 * i
        result = plugin.step(t, plant.q, load(t), reference, t, q_rate=plant.rate)
        assert result.ok
        plant.hold(result.command, 0.1)
    return plugin, result


def test_entry_point_and_config():
    found = {ep.name: ep for ep in entry_points(group="earthcut.mpc")}
    assert found["cvxpy"].load() is CvxpyMpc and CvxpyMpc.family == "mpc"
    assert CvxpyMpc.Config().steps == OsqpMpc.Config().steps
    with pytest.raises(pydantic.ValidationError):
        CvxpyMpc.Config(eps_abs=1e-4)  # an OSQP setting, not this plugin's


def test_unknown_solver_is_refused(machine):
    with pytest.raises(ValueError, match="not installed"):
        CvxpyMpc(machine, CvxpyMpc.Config(solver="NO_SUCH_SOLVER"))


@pytest.mark.parametrize("case", ["feasible", "power_limited"])
def test_first_step_command_matches_osqp(machine, case):
    if case == "feasible":
        reference, load, ticks = scenarios.gentle_motion(machine), scenarios.light_load(150.0), 15
    else:
        reference, load, ticks = scenarios.dig_cycle(1), scenarios.digging_load(1), 25
    osqp, expected = osqp_problem(machine, reference, load, ticks)
    problem = osqp.last_problem
    result = CvxpyMpc(machine).solve(problem)
    assert result.ok and result.solver_status == "optimal"
    power = result.power_use.max()
    assert (power > 0.999) if case == "power_limited" else (max(power, result.flow_use.max()) < 0.99)
    scale = machine.hydraulics.velocity_max
    assert np.abs(result.command - expected.command).max() / scale.min() < TOLERANCE
    assert np.abs(result.trajectory.u - expected.trajectory.u).max(axis=0) / scale == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("cost_space", ["tip", "configuration"])
def test_step_matches_osqp_from_the_same_state(machine, cost_space):
    """Through ``step``: both build the same problem from the same measured state and agree on the command."""
    reference, pressures = scenarios.dig_cycle(1), scenarios.digging_load(1)(2.0)
    q0, rate = reference.sample(1.9), np.array([0.05, -0.02, 0.05, 0.03])
    osqp = OsqpMpc(machine, OsqpMpc.Config(cost_space=cost_space, **TIGHT_OSQP))
    cvx = CvxpyMpc(machine, CvxpyMpc.Config(cost_space=cost_space))
    expected = osqp.step(2.0, q0, pressures, reference, 2.0, q_rate=rate)
    result = cvx.step(2.0, q0, pressures, reference, 2.0, q_rate=rate)
    assert expected.ok and result.ok
    assert np.abs(result.command - expected.command).max() / machine.hydraulics.velocity_max.min() < TOLERANCE


def test_another_solver(machine):
    """Any installed solver: SCS (first order, like OSQP; OSQP itself, through cvxpy without the fast build's
    deviation coordinates and row scaling, does not reach 1e-4 in 20 000 iterations here)."""
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    osqp, expected = osqp_problem(machine, reference, load, 25)
    result = CvxpyMpc(machine, CvxpyMpc.Config(solver="SCS", solver_options=dict(
        eps_abs=1e-6, eps_rel=1e-6, max_iters=50_000))).solve(osqp.last_problem)
    assert result.ok
    assert np.abs(result.command - expected.command).max() / machine.hydraulics.velocity_max.min() < TOLERANCE


@pytest.mark.parametrize("bad", ["nan_state", "wrong_pressures", "nan_reference_time"])
def test_bad_input_gives_a_safe_stop(machine, bad):
    plugin = CvxpyMpc(machine)
    reference, pressures, q0 = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0), machine.mid_stroke()
    t_ref = 0.0
    if bad == "nan_state":
        q0[2] = np.nan
    elif bad == "wrong_pressures":
        pressures = pressures[:3]
    else:
        t_ref = np.nan
    result = plugin.step(0.0, q0, pressures, reference, t_ref)
    assert not result.ok and np.array_equal(result.command, np.zeros(4))
    assert result.code == (MpcError.INVALID_REFERENCE if bad == "nan_reference_time" else MpcError.INVALID_STATE)


def test_failed_solve_gives_a_safe_stop(machine):
    """A solver that cannot finish (one iteration) is a safe stop with a reason, never an exception."""
    plugin = CvxpyMpc(machine, CvxpyMpc.Config(solver_options=dict(max_iter=1)))
    reference, pressures = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)
    result = plugin.step(0.0, reference.q[0], pressures, reference, 0.0)
    assert not result.ok and result.code in (MpcError.SOLVER_FAILED, MpcError.UNKNOWN) and result.reason
    assert np.array_equal(result.command, np.zeros(4))
