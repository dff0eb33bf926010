"""The ``ilqr_al`` MPC plugin: iLQR with an augmented Lagrangian, held to the ``osqp`` plugin and the simulator.

Tracking is judged on the plant (``plugins/mpc/plant.py``: the sim's valve lag, pump
saturation and swing acceleration) against ``osqp`` run on the same reference; limits on
the simulator's *own* valve openings and pressures every 10 ms (``SimBackend.actuators.spool``,
``true_pressures``), not on what the MPC planned; the LQ step of the backward pass against
an independent banded KKT solve of the same model.
"""

from __future__ import annotations

import math
from importlib.metadata import entry_points

import numpy as np
import pydantic
import pytest
from scipy.optimize import lsq_linear
from mpc_sim_loop import mpc_on_sim

from earthcut.backends.sim import scenarios as sim_scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.joint_filter import JointFilter
from earthcut.model.machine import build_machine
from earthcut.model.messages import ActuatorCommand
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.base import MpcPlugin
from earthcut.plugins.mpc.ilqr import solver as ilqr_solver
from earthcut.plugins.mpc.ilqr.backward import BoxDdp, box_qp
from earthcut.plugins.mpc.ilqr.inputs import ValveInputs
from earthcut.plugins.mpc.ilqr.kkt import BandedKkt
from earthcut.plugins.mpc.ilqr.terms import INPUT_ROWS, STROKE_ROWS, Terms
from earthcut.plugins.mpc.ilqr_al import IlqrAlMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import closed_loop
from earthcut.plugins.mpc.result import MpcError, MpcNote


def tip_rmse(machine, log) -> float:
    """RMS distance [m] between the plant's bucket tip and the reference's, over the run's ticks."""
    kin = machine.kinematics
    error = kin.tip_position(log.q) - kin.tip_position(log.q_ref)
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1))))


def assert_safe_stop(result, code):
    assert not result.ok and result.code == code and result.reason
    assert np.array_equal(result.command, np.zeros(4)) and np.all(result.trajectory.u == 0.0)
    message = result.actuator_command()
    assert isinstance(message, ActuatorCommand) and np.array_equal(message.velocities, np.zeros(4))


def test_entry_point_and_config():
    found = {ep.name: ep.load() for ep in entry_points(group="earthcut.mpc")}
    assert found["ilqr_al"] is IlqrAlMpc and issubclass(IlqrAlMpc, MpcPlugin) and IlqrAlMpc.family == "mpc"
    cfg = IlqrAlMpc.Config()
    assert cfg.steps == 150 and cfg.cost_space == "tip"  # the family's settings, same defaults as osqp's
    assert OsqpMpc.Config().position_weight == cfg.position_weight
    with pytest.raises(pydantic.ValidationError):
        IlqrAlMpc.Config(eps_abs=1e-4)  # an OSQP setting: not this plugin's
    with pytest.raises(pydantic.ValidationError):
        IlqrAlMpc.Config(penalty_initial=1e6, penalty_max=1e5)


def _dig_cycle_lq(machine):
    """The LQ model of a dig-cycle tick with many controls at their bounds, at a cold start: the plugin, its
    problem, terms, inputs, DDP, multipliers, penalties and the point they are taken at."""
    plugin = IlqrAlMpc(machine)
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    assert plugin.step(0.3, reference.q[0], load(0.3), reference, 0.3, q_rate=np.array([0.1, 0.05, -0.05, 0.1])).ok
    problem = plugin.last_problem
    n = problem.steps
    terms = Terms(problem, plugin.builder.outputs, machine.length_min, machine.length_max)
    inputs = ValveInputs(problem)
    ddp = BoxDdp(problem.lead, problem.step_lengths - problem.lead, inputs.gain, inputs.scale)
    lam = (np.zeros((n, INPUT_ROWS)), np.zeros((n, STROKE_ROWS)))
    mu = (np.full((n, INPUT_ROWS), 1e5), np.full((n, STROKE_ROWS), 1e5))
    x = plugin.solver._point(terms, inputs, problem, ilqr_solver.cold_controls(problem, inputs), lam, mu)
    return plugin, problem, terms, inputs, ddp, lam, mu, x


def test_backward_pass_step_is_the_banded_kkt_solution(machine):
    """On a dig-cycle tick with many controls at their bounds, the backward pass's step (its gains
    rolled out without clipping) is the minimiser of the same LQ model with the same controls held,
    solved independently as one banded KKT system."""
    plugin, problem, terms, inputs, ddp, lam, mu, x = _dig_cycle_lq(machine)
    n = problem.steps
    quad = terms.quadratic(x, lam, mu)
    policy = ddp.backward(quad, x.w)
    assert policy.clamped.sum() > 50 and policy.expected < 0.0
    y, steps = np.zeros(9), []
    y[8] = 1.0
    for k in range(n):  # the policy rolled out, unclipped
        dw = policy.gains[k] @ y
        steps.append(dw)
        y = y @ ddp.step_a[k] + dw @ ddp.step_b[k]
    steps = np.array(steps)
    target = np.where(policy.clamped, policy.gains[:, :, 8], 0.0)
    du = BandedKkt(n).solve(quad, problem.lead, problem.step_lengths - problem.lead, inputs.gain, inputs.scale, policy.clamped, target)
    assert np.abs(inputs.control_step(du) - steps).max() < 1e-8 * max(1.0, np.abs(steps).max())


def test_box_qp_is_the_bounded_least_squares_solution():
    """The backward pass's exact step QP ``min 1/2 d'Q d + q'd, lo <= d <= hi`` (all faces of the box at
    once) against scipy's bounded-variable least squares on the same problem, ``||L' d + L^-1 q||``."""
    rng = np.random.default_rng(7)
    active = 0
    for _ in range(300):
        a = rng.normal(size=(4, 4))
        quu = a @ a.T + 0.05 * np.eye(4)
        q = rng.normal(scale=3.0, size=4)
        w = rng.uniform(-1.0, 1.0, size=4)
        lo, hi = -1.0 - w, 1.0 - w
        d, held = box_qp(quu, q, lo, hi)
        chol = np.linalg.cholesky(quu)
        ref = lsq_linear(chol.T, -np.linalg.solve(chol, q), bounds=(lo, hi), method="bvls", tol=1e-14).x
        assert np.abs(d - ref).max() < 1e-8
        assert np.all(d >= lo) and np.all(d <= hi)
        on_bound = (np.abs(d - lo) < 1e-9) | (np.abs(d - hi) < 1e-9)
        assert np.array_equal(held, on_bound)
        active += held.any()
    assert active > 200  # most of them with a bound active


def test_forward_pass_is_the_clipped_rollout(machine):
    """The forward pass (one product a step, the clipping test on floats) rolls the policy out as a plain
    step-by-step rollout with the controls clipped to the box does, for every step length."""
    plugin, problem, terms, inputs, ddp, lam, mu, x = _dig_cycle_lq(machine)
    n = problem.steps
    alphas = ilqr_solver.STEPS
    for damping in (0.0, 10.0):
        policy = ddp.backward(terms.quadratic(x, lam, mu), x.w, damping)
        ws = ddp.forward(policy, x.w, alphas)
        clipped = 0
        for a, alpha in enumerate(alphas):
            y = np.zeros(9)
            y[8] = alpha
            for k in range(n):
                free = x.w[k] + policy.gains[k] @ y
                wk = np.clip(free, -1.0, 1.0)
                clipped += np.any(wk != free)
                assert np.abs(ws[a, k] - wk).max() < 1e-10
                y = y @ ddp.step_a[k] + (wk - x.w[k]) @ ddp.step_b[k]
        assert clipped > 0  # the clipping is exercised


@pytest.mark.parametrize("cost_space", ["tip", "configuration"])
def test_feasible_reference_is_tracked_as_osqp_tracks_it(machine, cost_space):
    """Velocity steps at 0, 6 and 12 s within every limit: between them both track to the same error."""
    runs = {}
    for cls in (IlqrAlMpc, OsqpMpc):
        log = closed_loop(cls(machine, cls.Config(cost_space=cost_space)), scenarios.gentle_motion(machine),
                          scenarios.light_load(100.0), 150)
        assert log.ok.all() and log.flow_ratio.max() < 0.9
        t = np.append(log.tick_times, 15.0)
        steady = ((t > 1.5) & (t < 5.0)) | ((t > 7.5) & (t < 11.0)) | (t > 13.5)
        runs[cls.name] = (log.tracking_error[steady].max(axis=0), log.tracking_error.max(axis=0))
    steady, worst = runs["ilqr_al"]
    assert steady[0] < 5e-3 and steady[1:].max() < 2e-3  # the thresholds osqp's own test holds it to
    # and the same as osqp's (measured: equal to 1e-5 m and rad; the swing's lag behind the steps too)
    assert np.all(steady <= runs["osqp"][0] + 2e-4)
    assert np.all(worst <= runs["osqp"][1] * 1.02 + 1e-4)


def test_large_swing_with_the_arm_moving_is_tracked_no_worse_than_osqp(machine):
    """120 deg of swing at the reference rate while the arm folds in and the bucket curls 70 deg.

    The tip's error is then mostly the swing's lag behind a reference that starts at 30 deg/s from
    rest (the cabin accelerates at 30 deg/s^2): osqp linearises the tip around a prediction that
    lags the reference by up to 0.4 m; ilqr_al re-evaluates the kinematics at every iterate and keeps
    the swing's acceleration exactly (osqp's plan exceeds it by a few per cent, which the plant does not
    allow). Measured tip RMSE: ilqr_al 0.0703 m, osqp 0.0694 m.
    """
    kin = machine.kinematics
    q0 = kin.ik_one(7.5, 1.0, math.radians(-90.0))
    q1 = kin.ik_one(5.0, 3.0, math.radians(-160.0))
    q1[0] = math.radians(120.0)
    reference = Trajectory(np.array([0.0, 1.0, 5.0, 9.0]), np.stack([q0, q0, q1, q1]))
    load = scenarios.light_load(100.0)
    ilqr = closed_loop(IlqrAlMpc(machine), reference, load, 90)
    osqp = closed_loop(OsqpMpc(machine), reference, load, 90)
    assert ilqr.ok.all() and ilqr.max_violation_ratio <= 0.01
    assert tip_rmse(machine, ilqr) <= 1.03 * tip_rmse(machine, osqp)
    assert np.linalg.norm(kin.tip_position(ilqr.q[-1]) - kin.tip_position(q1)) < 0.01  # and it gets there


def test_reference_past_the_stroke_ends_gives_safe_commands(machine):
    mid = machine.mid_stroke()
    beyond = np.array([0.3, machine.length_max[0] + 0.2, machine.length_min[1] - 0.2, machine.length_max[2] + 0.1])
    reference = Trajectory(np.array([0.0, 6.0, 10.0]), np.stack([mid, beyond, beyond]))
    plugin = IlqrAlMpc(machine)
    load = scenarios.light_load(150.0)
    log = closed_loop(plugin, reference, load, 100)
    assert log.ok.all()
    assert log.stroke_excess <= 1e-6  # never beyond an end (the plant has no end stops)
    assert np.abs(log.q[-1, 1:] - machine.kinematics.clip_to_strokes(beyond)[1:]).max() < 2e-3  # up to them
    assert log.max_violation_ratio <= 0.015
    result = plugin.step(10.0, log.q[-1], load(10.0), reference, 10.0)
    assert MpcNote.REFERENCE_OUTSIDE_STROKE in result.notes


def test_dig_cycle_keeps_the_limits_on_the_plant(machine):
    """The bench's reference (twice as fast as the pumps allow) with the digging pressures."""
    log = closed_loop(IlqrAlMpc(machine), scenarios.dig_cycle(1), scenarios.digging_load(1), 60)
    assert log.ok.all()
    assert log.flow_ratio.max() > 0.99  # the limit is really reached
    assert log.max_violation_ratio <= 0.015  # the pressure ramp within a tick, as for osqp (docs/mpc.md)
    assert log.velocity_ratio.max() <= 1.0 + 1e-6


@pytest.mark.slow
def test_power_and_flow_limits_hold_on_the_simulator(machine):
    """On the sim, from the filtered state, with the engine cut to 100 kW so that the power limit binds at
    the pressures the arm's own weight and speed make (~80 bar) as well as the pump flow: what the sim's
    valves open to, at the sim's true pressures every 10 ms, stays within 1 % of both limits.
    Measured: flow 1.0036, power 0.9954 (osqp on the same run: 1.0049, 1.0156)."""
    spec = machine.spec
    weak = build_machine(spec.model_copy(update={"hydraulics": spec.hydraulics.model_copy(
        update={"engine_power_kw": 100.0})}))
    kin, hyd = weak.kinematics, weak.hydraulics
    q0 = kin.ik_one(7.0, 1.5, math.radians(-100.0))
    q1 = kin.ik_one(5.0, 4.0, math.radians(-150.0))
    q1[0] = math.radians(60.0)
    q2 = kin.ik_one(8.0, 1.0, math.radians(-70.0))
    q2[0] = math.radians(-20.0)
    reference = Trajectory(np.array([0.0, 2.0, 4.0, 6.0, 9.0]), np.stack([q0, q0, q1, q2, q2]))
    backend = SimBackend(weak, sim_scenarios.flat_site(), sim_scenarios.quiet(noise_scale=1.0, repose_rate=0.0),
                         seed=1)
    backend.start()
    backend.place_arm(q0)
    flow, power = [], []
    for _ in mpc_on_sim(backend, IlqrAlMpc(weak), JointFilter(weak), reference, 90):
        spool = backend.actuators.spool
        flow.append(hyd.pump_flow(spool) / hyd.pump_flow_max)
        power.append(hyd.power(spool, backend.true_pressures) / hyd.power_max)
    backend.close()
    assert max(flow) > 0.99 and max(power) > 0.97  # both limits active
    assert max(flow) <= 1.01 and max(power) <= 1.01


@pytest.mark.parametrize("q, pressures", [
    (np.array([0.0, np.nan, 3.6, 2.1]), None),
    (np.array([0.0, 3.0, 3.6]), None),
    (None, np.full((4, 2), np.inf)),
])
def test_unusable_measurements_stop_safely(machine, q, pressures):
    reference, p = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)
    result = IlqrAlMpc(machine).step(0.0, reference.q[0] if q is None else q, p if pressures is None else pressures,
                                     reference, 0.0)
    assert_safe_stop(result, MpcError.INVALID_STATE)


def test_a_non_finite_or_failed_solve_stops_safely_and_the_next_tick_recovers(machine, monkeypatch):
    reference, p = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)
    plugin = IlqrAlMpc(machine)
    assert plugin.step(0.0, reference.q[0], p, reference, 0.0).ok
    outputs = plugin.builder.outputs

    def diverging(q):
        h, jac = outputs(q)
        return h * np.nan, jac

    with monkeypatch.context() as patch:
        patch.setattr(plugin.solver, "outputs", diverging)
        assert_safe_stop(plugin.step(0.1, reference.q[0], p, reference, 0.1), MpcError.SOLVER_FAILED)

    def singular(self, quad, w, damping=0.0):
        raise np.linalg.LinAlgError("singular control block")

    with monkeypatch.context() as patch:
        patch.setattr(BoxDdp, "backward", singular)
        result = plugin.step(0.2, reference.q[0], p, reference, 0.2)
        assert_safe_stop(result, MpcError.SOLVER_FAILED)
        assert "singular" in result.reason

    def exploding(self, problem, start):
        raise RuntimeError("solver exploded")

    with monkeypatch.context() as patch:
        patch.setattr(ilqr_solver.AlIlqr, "solve", exploding)
        result = plugin.step(0.3, reference.q[0], p, reference, 0.3)
        assert_safe_stop(result, MpcError.UNKNOWN)
        assert "exploded" in result.reason
    recovered = plugin.step(0.4, reference.q[0], p, reference, 0.4)
    assert recovered.ok and np.all(np.isfinite(recovered.command))
