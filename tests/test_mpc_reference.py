"""The OSQP build solves the same QP as the ``cvxpy`` plugin's readable formulation of the tracking problem.

The cvxpy problem (:func:`earthcut.plugins.mpc.cvxpy_mpc.formulate`) is written in
plain constraints on named variables and solved with Clarabel at tight tolerances —
sharing none of the OSQP build's index maps, slot layout or row scaling. Both must give
the same optimal inputs. The problem data they share (tip Jacobian and outputs at the
linearisation states, power coefficients at the measured pressures, the valve lag) is
checked here against the machine model directly.
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.cvxpy_mpc import CvxpyMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import KinematicPlant
from earthcut.plugins.mpc.result import LocalTrajectory
from earthcut.plugins.mpc.warm_start import rollout

TIGHT = dict(eps_abs=1e-7, eps_rel=1e-7, max_iter=200_000, check_termination=25, scaling=10)
CLARABEL_TIGHT = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, max_iter=500)


def check_problem_data(machine, problem, pressures, cost_space: str) -> None:
    """The problem's data as the machine model gives it (what the cvxpy formulation takes on trust)."""
    kin, hyd = machine.kinematics, machine.hydraulics
    h = np.diff(problem.times)
    a = 1.0 - np.exp(-h / hyd.time_constant)
    assert np.allclose(problem.lag, a) and np.allclose(problem.lead, h / a - hyd.time_constant)
    plus, minus = hyd.power_coefficients(pressures)
    assert np.allclose(problem.power_plus, plus) and np.allclose(problem.power_minus, minus)
    if cost_space == "tip":
        tip, jac = kin.tip_jacobian(problem.q_lin)
        assert np.allclose(problem.jac, jac, atol=1e-9)
        assert np.allclose(problem.h_lin, np.column_stack([tip, kin.planar(problem.q_lin).bucket_angle]))
        pose = kin.planar(problem.q_ref)
        assert np.allclose(problem.h_ref, np.column_stack([kin.plane_to_site(problem.q_ref[:, 0], pose.tip),
                                                           pose.bucket_angle]))
    else:
        assert np.allclose(problem.jac, np.eye(4)) and np.allclose(problem.h_lin, problem.q_lin)


def reference_inputs(machine, problem, pressures, cost_space: str) -> np.ndarray:
    """Optimal inputs (N, 4) of the tracking QP: the ``cvxpy`` plugin's formulation, solved tightly."""
    check_problem_data(machine, problem, pressures, cost_space)
    plugin = CvxpyMpc(machine, CvxpyMpc.Config(cost_space=cost_space, solver="CLARABEL",
                                               solver_options=CLARABEL_TIGHT))
    result = plugin.solve(problem)
    assert result.ok and result.solver_status == "optimal", result.reason
    return result.trajectory.u


def tick_after(machine, plugin, reference, load, ticks: int, q0=None):
    """Run ``ticks`` closed-loop ticks and return the last result and the pressures it saw."""
    plant = KinematicPlant(machine, reference.q[0] if q0 is None else q0, load)
    for i in range(ticks):
        t = 0.1 * i
        pressures = load(t)
        result = plugin.step(t, plant.q, pressures, reference, t, q_rate=plant.rate)
        plant.hold(result.command, 0.1)
    return result, pressures


def solved_tightly(machine, problem):
    """The OSQP build's solution of ``problem`` at tight tolerances."""
    result = OsqpMpc(machine, OsqpMpc.Config(**TIGHT)).solve(problem)
    assert result.ok and result.solver_status == "solved"
    return result


@pytest.mark.parametrize("cost_space", ["tip", "configuration"])
def test_constrained_tick_matches_cvxpy(machine, cost_space):
    plugin = OsqpMpc(machine, OsqpMpc.Config(cost_space=cost_space))
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    _, pressures = tick_after(machine, plugin, reference, load, 25)  # digging, linearised on a prediction
    problem = plugin.last_problem
    result = solved_tightly(machine, problem)
    assert np.abs(problem.q_lin - problem.q_ref).max() > 0.05  # the linearisation is not just the reference
    assert result.flow_use.max() > 0.999 or result.power_use.max() > 0.999  # a limit is active
    expected = reference_inputs(machine, problem, pressures, cost_space)
    scale = machine.hydraulics.velocity_max
    assert np.abs(result.trajectory.u - expected).max(axis=0) / scale == pytest.approx(0.0, abs=1e-4)


def test_start_outside_stroke_matches_cvxpy(machine):
    plugin = OsqpMpc(machine)
    q0 = machine.mid_stroke()
    q0[1] = machine.length_min[0] - 0.03  # boom 3 cm short of its stroke
    q0[3] = machine.length_max[2] + 0.02  # bucket 2 cm beyond
    reference, pressures = scenarios.gentle_motion(machine), scenarios.light_load(150.0)(0.0)
    assert plugin.step(0.0, q0, pressures, reference, 0.0).ok
    result = solved_tightly(machine, plugin.last_problem)
    # the relaxed stroke bounds make both cylinders move back in once the valves have opened (after the
    # lag tau: the bound is the path q0 -/+ s tau +/- s t of reversing at the recovery speed s)
    problem = plugin.last_problem
    later = (problem.times[1:] - problem.times[0]) >= 2 * machine.hydraulics.time_constant
    assert min(problem.stroke_lo[later, 0].min() - q0[1], q0[3] - problem.stroke_hi[later, 2].max()) > 0
    expected = reference_inputs(machine, plugin.last_problem, pressures, "tip")
    assert np.abs(result.trajectory.u - expected).max(axis=0) / machine.hydraulics.velocity_max == \
        pytest.approx(0.0, abs=1e-4)


def test_unconstrained_tick_matches_cvxpy(machine):
    plugin = UnconstrainedTracker(machine)
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    _, pressures = tick_after(machine, plugin, reference, load, 25)
    assert not plugin.last_problem.constrained
    result = solved_tightly(machine, plugin.last_problem)
    assert result.flow_use.max() > 1.5  # the same data without limits asks for far more than the pumps give
    expected = reference_inputs(machine, plugin.last_problem, pressures, "tip")
    assert np.abs(result.trajectory.u - expected).max(axis=0) / machine.hydraulics.velocity_max == \
        pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("ticks", [5, 25, 60])
def test_default_tolerances_give_the_reference_command(machine, ticks):
    """What the plugin runs with (eps 1e-4): the command it sends is within 0.5 % of each velocity limit.

    Far ahead in the horizon the inputs may differ by more; they are re-planned many
    times before they are executed.
    """
    plugin = OsqpMpc(machine)
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    result, pressures = tick_after(machine, plugin, reference, load, ticks)
    problem = plugin.last_problem
    expected = reference_inputs(machine, problem, pressures, "tip")
    tau = problem.time_constant
    plan = LocalTrajectory(problem.times, rollout(problem.q0, expected, problem.step_lengths, problem.v0, tau),
                           expected, np.vstack([problem.v0, expected]), tau)
    error = np.abs(result.command - plan.mean_input(plugin.config.tick)) / machine.hydraulics.velocity_max
    assert error.max() < 5e-3
