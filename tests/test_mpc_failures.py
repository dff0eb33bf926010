"""A tick never raises: bad inputs and solver failures give a safe stop with a reason code."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.messages import ActuatorCommand
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.result import MpcError


@pytest.fixture(scope="module")
def plugin(machine):
    return OsqpMpc(machine)


@pytest.fixture
def setting(machine):
    return scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)


def assert_safe_stop(result, code):
    assert not result.ok
    assert result.code == code and result.reason
    assert np.array_equal(result.command, np.zeros(4))
    assert np.all(result.trajectory.u == 0.0)
    command = result.actuator_command()
    assert isinstance(command, ActuatorCommand) and np.array_equal(command.velocities, np.zeros(4))


@pytest.mark.parametrize("q, pressures", [
    (np.array([0.0, np.nan, 3.6, 2.1]), None),
    (np.array([0.0, 3.0, 3.6]), None),
    (None, np.full((4, 2), np.inf)),
    (None, np.zeros(4)),
])
def test_unusable_measurements_stop_safely(plugin, setting, q, pressures):
    reference, p = setting
    result = plugin.step(0.0, reference.q[0] if q is None else q, p if pressures is None else pressures,
                         reference, 0.0)
    assert_safe_stop(result, MpcError.INVALID_STATE)


def test_unusable_reference_stops_safely(plugin, setting):
    reference, p = setting
    broken = Trajectory(reference.t, np.where(np.arange(len(reference.t))[:, None] == 2, np.nan, reference.q))
    assert_safe_stop(plugin.step(0.0, reference.q[0], p, broken, 0.0), MpcError.INVALID_REFERENCE)
    assert_safe_stop(plugin.step(0.0, reference.q[0], p, reference, float("nan")), MpcError.INVALID_REFERENCE)


def test_solver_exception_stops_safely_and_the_next_tick_recovers(machine, setting, monkeypatch):
    reference, p = setting
    plugin = OsqpMpc(machine)
    assert plugin.step(0.0, reference.q[0], p, reference, 0.0).ok

    def broken(**_):
        raise RuntimeError("solver exploded")

    with monkeypatch.context() as patch:
        patch.setattr(plugin._solver, "solve", broken)
        result = plugin.step(0.1, reference.q[0], p, reference, 0.1)
    assert_safe_stop(result, MpcError.UNKNOWN)
    assert "solver exploded" in result.reason
    assert plugin.step(0.2, reference.q[0], p, reference, 0.2).ok


@pytest.mark.parametrize("kind", ["contradictory", "unreachable"])
def test_infeasible_qp_stops_safely(machine, setting, monkeypatch, kind):
    """Cannot happen with the relaxed stroke bounds; forced here by replacing them."""
    reference, p = setting
    plugin = OsqpMpc(machine)
    lo, hi = machine.length_min, machine.length_max

    def broken(times, q0, v0, pressures):
        n = len(times) - 1
        if kind == "contradictory":  # lower bounds above upper bounds: caught before the solver
            return np.tile(hi + 0.1, (n, 1)), np.tile(lo, (n, 1)), False
        # the boom would have to extend 10 cm in the first step: OSQP proves it infeasible
        low = np.tile(lo, (n, 1))
        low[:, 0] = q0[1] + 0.1
        return low, np.tile(hi + 1.0, (n, 1)), False

    monkeypatch.setattr(plugin.builder, "stroke_bounds", broken)
    result = plugin.step(0.0, reference.q[0], p, reference, 0.0)
    assert_safe_stop(result, MpcError.INFEASIBLE)
    assert ("contradictory" if kind == "contradictory" else "primal infeasible") in result.reason


def test_running_out_of_iterations_stops_safely_and_continues(machine, setting):
    reference, p = setting
    plugin = OsqpMpc(machine, OsqpMpc.Config(max_iter=1))
    far = machine.mid_stroke()  # far from the reference start: the first iterate breaks the limits
    result = plugin.step(0.0, far, p, reference, 0.0)
    assert_safe_stop(result, MpcError.MAX_ITERATIONS)
    assert "iterations" in result.reason
    assert result.iterations == 1


def test_real_time_budget_bounds_the_solve_only_on_a_real_time_backend(machine, setting):
    """A budget far below one iteration's time stops the solve at its first iteration on a real-time backend; in
    simulation (the default, and after bound_solve_time(False)) the same plugin solves to the end."""
    reference, p = setting
    far = machine.mid_stroke()
    plugin = OsqpMpc(machine, OsqpMpc.Config(realtime_budget_s=1e-7))
    simulated = plugin.step(0.0, far, p, reference, 0.0)
    assert simulated.ok and simulated.solver_status == "solved" and simulated.iterations > 2

    plugin.reset()
    plugin.bound_solve_time(True)
    bounded = plugin.step(0.0, far, p, reference, 0.0)
    assert_safe_stop(bounded, MpcError.MAX_ITERATIONS)
    assert "time limit" in bounded.reason and bounded.iterations <= 2

    plugin.reset()
    plugin.bound_solve_time(False)
    again = plugin.step(0.0, far, p, reference, 0.0)
    assert again.ok and again.iterations == simulated.iterations
    assert np.allclose(again.command, simulated.command, atol=1e-9)
