"""The OSQP build solves the same QP as an independent cvxpy formulation of the tracking problem.

The cvxpy problem is written from the physics (hydraulic areas and power
coefficients from the machine model, the valve lag and swing acceleration from the
machine file, the tip Jacobian from the kinematics at the problem's linearisation
states) in absolute coordinates with plain constraints,
and solved with Clarabel — sharing none of the OSQP build's index maps, deviation
coordinates or row scaling. Both must give the same optimal inputs.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import KinematicPlant
from earthcut.plugins.mpc.result import LocalTrajectory
from earthcut.plugins.mpc.warm_start import rollout

TIGHT = dict(eps_abs=1e-7, eps_rel=1e-7, max_iter=200_000, check_termination=25, scaling=10)


def reference_inputs(machine, problem, pressures, cost_space: str) -> np.ndarray:
    """Optimal inputs (N, 4) of the tracking QP, formulated in cvxpy from the machine model."""
    kin, hyd = machine.kinematics, machine.hydraulics
    n = problem.steps
    h = np.diff(problem.times)
    x = cp.Variable((n + 1, 4))
    up = cp.Variable((n, 4), nonneg=True)
    um = cp.Variable((n, 4), nonneg=True)
    # the valve lag: velocity u_k at the end of step k, u_{-1} the start's; the exact first-order lag
    # moves c u_k + (h - c) u_{k-1} over the step, c = h / a - tau, a = 1 - exp(-h / tau)
    tau = hyd.time_constant
    a = 1.0 - np.exp(-h / tau)
    c = h / a - tau
    u = up - um
    previous = cp.vstack([problem.v0[None, :], u[:-1]])
    constraints = [x[0] == problem.q0,
                   x[1:] == x[:-1] + cp.multiply(c[:, None], u) + cp.multiply((h - c)[:, None], previous)]
    if problem.constrained:
        # the valve references stay within the velocity limits; the swing accelerates at <= 30 deg/s^2
        accel = np.radians(machine.spec.swing.max_acceleration)
        constraints += [cp.abs(u[:, 0] - previous[:, 0]) <= accel * h,
                        cp.abs(u[:, 1:] - cp.multiply((1 - a)[:, None], previous[:, 1:]))
                        <= np.outer(a, hyd.velocity_max[1:])]
    if problem.constrained:
        plus, minus = hyd.power_coefficients(pressures)
        constraints += [
            up @ hyd.extend_area + um @ hyd.retract_area <= hyd.pump_flow_max,
            up @ plus + um @ minus <= hyd.power_max,
            up <= hyd.velocity_max, um <= hyd.velocity_max,
            x[1:, 1:] >= problem.stroke_lo, x[1:, 1:] <= problem.stroke_hi,
        ]
    # tracking error e_k = h(q_lin) + J (x - q_lin) - h(q_ref), weighted per step and output
    if cost_space == "tip":
        tip, jac = kin.tip_jacobian(problem.q_lin)
        h_lin = np.column_stack([tip, kin.planar(problem.q_lin).bucket_angle])
        pose = kin.planar(problem.q_ref)
        h_ref = np.column_stack([kin.plane_to_site(problem.q_ref[:, 0], pose.tip), pose.bucket_angle])
    else:
        jac = np.broadcast_to(np.eye(4), (n + 1, 4, 4))
        h_lin, h_ref = problem.q_lin, problem.q_ref
    big_j = sp.block_diag(list(jac), format="csr")
    offset = (h_lin - np.einsum("kij,kj->ki", jac, problem.q_lin) - h_ref).ravel()
    error = big_j @ cp.vec(x, order="C") + offset
    weight = np.sqrt(np.outer(problem.step_weight, problem.output_weight)).ravel()
    reg = np.sqrt(np.outer(problem.step_weight, problem.config_weight))
    r = problem.input_weight
    cost = (cp.sum_squares(cp.multiply(weight, error)) + cp.sum_squares(cp.multiply(reg, x - problem.q_ref))
            + cp.sum(cp.multiply(r, cp.square(up) + cp.square(um)))
            - 2 * cp.sum(cp.multiply(r * problem.u_ref, up - um)))
    with warnings.catch_warnings():  # cvxpy: "expressions that don't support CPP backend"
        warnings.simplefilter("ignore", UserWarning)
        cp.Problem(cp.Minimize(cost), constraints).solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10,
                                                          tol_feas=1e-10, max_iter=500)
    return up.value - um.value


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
