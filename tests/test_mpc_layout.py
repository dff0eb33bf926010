"""The QP's index maps and values: every block lands in its CSC slots, rows compute the physics."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.hydraulics import split_velocity
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.assembly import QpAssembler
from earthcut.plugins.mpc.base import MpcConfig
from earthcut.plugins.mpc.problem import ProblemBuilder, time_grid
from earthcut.plugins.mpc.qp_layout import QpLayout, SparsePattern
from earthcut.plugins.mpc.warm_start import Solution, WarmStarter, rollout


def test_sparse_pattern_puts_each_block_in_its_slots():
    rng = np.random.default_rng(0)
    blocks = {"a": (np.array([[0, 3], [2, 1]]), np.array([[1, 1], [0, 4]])), "b": (np.array([4, 0]), np.array([2, 0]))}
    pattern = SparsePattern((5, 5), blocks)
    data = np.zeros(pattern.nnz)
    dense = np.zeros((5, 5))
    for name, (rows, cols) in blocks.items():
        values = rng.normal(size=np.shape(rows))
        data[pattern.slots[name]] = values
        dense[rows, cols] = values
    assert np.array_equal(pattern.matrix(data).toarray(), dense)
    with pytest.raises(ValueError, match="duplicate"):
        SparsePattern((2, 2), {"a": (np.array([0]), np.array([0])), "b": (np.array([0]), np.array([0]))})


def test_layout_sizes():
    lay = QpLayout(150)
    assert lay.n_var == 4 * 151 + 8 * 150
    assert lay.n_con == 4 + 4 * 150 + 150 + 150 + 3 * 150 + 8 * 150 + 4 * 150  # ... + ramp rows
    # init, dynamics (incl. the previous step's velocity), flow and power, strokes, bounds, ramps
    assert lay.A.nnz == 4 + (16 * 150 + 8 * 149) + 16 * 150 + 3 * 150 + 8 * 150 + (8 * 150 + 8 * 149)
    assert lay.P.nnz == 10 * 151 + 8 * 150  # upper triangle of each state's 4 x 4 block, input diagonals
    z = np.arange(lay.n_var, dtype=float)
    assert np.array_equal(lay.join(*lay.split(z)), z)


def test_time_grid_is_aligned_to_machine_time():
    dt = 0.04
    for time in (0.0, 0.1, 0.2, 0.3, 12.345):
        grid = time_grid(time, dt, 150)
        assert grid[0] == time and len(grid) == 151
        assert 0.25 * dt - 1e-12 <= grid[1] - grid[0] < 1.25 * dt
        assert np.allclose(np.diff(grid[1:]), dt)
        assert np.allclose(grid[1:] / dt, np.round(grid[1:] / dt))
    assert set(time_grid(0.1, dt, 150)[3:]) & set(time_grid(0.2, dt, 150))  # later ticks share points


@pytest.fixture(scope="module")
def problem(machine):
    builder = ProblemBuilder(machine, MpcConfig())
    reference = scenarios.dig_cycle(1)
    q0 = reference.q[0] + np.array([0.02, -0.03, 0.05, 0.01])
    pressures = scenarios.digging_load(1)(3.0)
    v0 = np.array([0.1, 0.02, -0.03, 0.05])  # moving already
    return builder.build(builder.time_grid(0.1), q0, pressures, reference, 0.1, v0=v0), pressures


def test_rows_compute_flow_power_strokes_and_dynamics(machine, problem):
    problem, pressures = problem
    hyd = machine.hydraulics
    lay = QpLayout(problem.steps)
    values = QpAssembler(lay).values(problem)
    A = lay.A.matrix(values.Ax)
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, (problem.steps, 4)) * hyd.velocity_max
    q = rollout(problem.q0, u, problem.step_lengths, problem.v0, problem.time_constant)
    z = lay.join(q - problem.q0, *split_velocity(u))
    row = A @ z
    r = lay.rows
    assert np.allclose(row[r.init], 0.0) and np.allclose(row[r.dyn], values.l[r.dyn], atol=1e-12)
    assert np.array_equal(values.l[r.dyn], values.u[r.dyn])
    # ramp rows: u_k - g u_{k-1} in units of the velocity limit, the measured velocity's part in the bounds
    previous = np.vstack([problem.v0, u[:-1]])
    ramp = (u - problem.ramp_gain * previous) / hyd.velocity_max
    offset = np.zeros_like(ramp)
    offset[0] = problem.ramp_gain[0] * problem.v0 / hyd.velocity_max
    assert np.allclose(row[r.ramp] - offset, ramp)
    a = 1 - np.exp(-problem.step_lengths / hyd.time_constant)
    assert np.allclose(problem.ramp_max[:, 1:], a[:, None] * hyd.velocity_max[1:])  # |valve reference| <= vmax
    assert np.allclose(problem.ramp_max[:, 0], np.radians(30.0) * problem.step_lengths)  # swing: 30 deg/s^2
    assert np.allclose(row[r.flow], hyd.pump_flow(u) / hyd.pump_flow_max)
    assert np.allclose(row[r.power], hyd.power(u, pressures) / hyd.power_max)
    assert np.allclose(row[r.stroke], q[1:, 1:] - problem.q0[1:])
    assert np.allclose(row[r.bound_up] - row[r.bound_um], u / hyd.velocity_max)
    assert np.all(values.l <= values.u)


def test_prediction_is_the_valve_lag(machine, problem):
    """The model's states are those of a first-order lag driven by the valve references, integrated finely."""
    problem, _ = problem
    tau = machine.hydraulics.time_constant
    rng = np.random.default_rng(5)
    u = rng.uniform(-1, 1, (problem.steps, 4)) * machine.hydraulics.velocity_max
    q = rollout(problem.q0, u, problem.step_lengths, problem.v0, tau)
    # the references that take the velocity from u[k-1] to u[k] over step k through the lag
    a = 1 - np.exp(-problem.step_lengths / tau)
    previous = np.vstack([problem.v0, u[:-1]])
    reference = (u - (1 - a)[:, None] * previous) / a[:, None]
    fine = 400  # sub-steps per step, exact exponential per sub-step: position by the trapezoid rule
    x, v = problem.q0.copy(), problem.v0.copy()
    for k in range(12):
        h = problem.step_lengths[k] / fine
        for _ in range(fine):
            v_next = reference[k] + (v - reference[k]) * np.exp(-h / tau)
            x += 0.5 * h * (v + v_next)
            v = v_next
        assert np.allclose(v, u[k], atol=1e-9)
        assert np.allclose(x, q[k + 1], atol=1e-6)


def test_objective_is_the_tracking_cost(machine, problem):
    """½ z'Pz + q'z differs from the cost written out directly by a constant only."""
    problem, _ = problem
    lay = QpLayout(problem.steps)
    values = QpAssembler(lay).values(problem)
    P = lay.P.matrix(values.Px).toarray()
    P = P + np.triu(P, 1).T  # OSQP stores the upper triangle
    rng = np.random.default_rng(2)

    def direct(q, up, um):
        e = problem.h_lin + np.einsum("kij,kj->ki", problem.jac, q - problem.q_lin) - problem.h_ref
        cost = np.sum(problem.step_weight[:, None] * problem.output_weight * e**2)
        cost += np.sum(problem.step_weight[:, None] * problem.config_weight * (q - problem.q_ref) ** 2)
        cost += np.sum(problem.input_weight * (up**2 + um**2 - 2 * problem.u_ref * (up - um)))
        return cost

    def qp(q, up, um):
        z = lay.join(q - problem.q0, up, um)
        return 0.5 * z @ P @ z + values.q @ z

    samples = []
    for _ in range(3):
        q = problem.q0 + rng.normal(scale=0.1, size=(problem.steps + 1, 4))
        up, um = rng.uniform(0, 0.3, (2, problem.steps, 4))
        samples.append(direct(q, up, um) - qp(q, up, um))
    assert np.allclose(samples, samples[0], rtol=0, atol=1e-6 * abs(direct(q, up, um)))


def test_tip_outputs_match_the_kinematics(machine):
    builder = ProblemBuilder(machine, MpcConfig())
    rng = np.random.default_rng(3)
    q = np.column_stack([rng.uniform(-3, 3, 50), rng.uniform(machine.length_min, machine.length_max, (50, 3))])
    h, jac = builder.outputs(q)
    tip, tip_jac = machine.kinematics.tip_jacobian(q)
    assert np.allclose(h[:, :3], tip) and np.allclose(jac, tip_jac)
    assert np.allclose(h[:, 3], machine.kinematics.planar(q).bucket_angle)


def test_warm_start_carries_the_plan_over_to_the_next_grid(machine):
    lay = QpLayout(150)
    warm = WarmStarter(lay)
    old_times = time_grid(0.2, 0.04, 150)
    rng = np.random.default_rng(4)
    u = rng.normal(size=(150, 4))
    q0 = np.array([0.0, 3.0, 4.0, 2.5])
    q = rollout(q0, u, np.diff(old_times))  # the integrator model (WarmStarter without a lag)
    previous = Solution(old_times, lay.join(q - q0, *split_velocity(u)), rng.normal(size=lay.n_con))
    new_times = time_grid(0.3, 0.04, 150)  # first step 0.30-0.32 lies in the old step 0.28-0.32
    q_new = np.interp(0.3, old_times, q[:, 1])
    prediction = warm.predict(previous, new_times, np.array([q[0, 0], q_new, q[0, 2], q[0, 3]]))
    _, up, um = lay.split(prediction.z)
    assert np.allclose((up - um)[:148], u[2:])  # aligned steps carry over exactly
    assert np.allclose((up - um)[148:], u[-1])  # beyond the old horizon: the last input held
    assert np.isclose(prediction.q_lin[1, 1], q[3, 1])  # the prediction rolls out to the old plan
    assert warm.predict(previous, time_grid(0.1, 0.04, 150), q0) is None  # time went back
    assert warm.predict(None, new_times, q0) is None
