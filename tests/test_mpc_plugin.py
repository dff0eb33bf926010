"""The MPC plugins as the executive finds them: entry points, family, config validation, API."""

from __future__ import annotations

from importlib.metadata import entry_points

import numpy as np
import pydantic
import pytest

from earthcut.model.messages import ActuatorCommand, MachineState
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.base import MpcPlugin
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc


def test_entry_points_resolve_to_the_plugins():
    found = {ep.name: ep.load() for ep in entry_points(group="earthcut.mpc")}
    assert found["osqp"] is OsqpMpc and found["unconstrained"] is UnconstrainedTracker
    for name, cls in found.items():
        assert issubclass(cls, MpcPlugin) and cls.family == "mpc" and cls.name == name


def test_config_is_validated():
    assert OsqpMpc.Config().steps == 150  # 6 s at 0.04 s
    assert OsqpMpc.Config(horizon=2.0, dt=0.05).steps == 40
    with pytest.raises(pydantic.ValidationError):
        OsqpMpc.Config(horizon_s=6.0)  # unknown key
    with pytest.raises(pydantic.ValidationError):
        OsqpMpc.Config(horizon=0.01, dt=0.04)
    with pytest.raises(pydantic.ValidationError):
        OsqpMpc.Config(limit_margin=1.2)


def test_step_returns_a_plan_and_a_command(machine):
    plugin = OsqpMpc(machine, OsqpMpc.Config(horizon=2.0))
    reference = scenarios.dig_cycle(1)
    pressures = scenarios.digging_load(1)(0.0)
    result = plugin.track(MachineState(time=5.0, q=reference.q[0], q_rate=np.zeros(4), pressures=pressures),
                          reference, 0.0)
    assert result.ok and result.iterations > 0 and result.step_ms > 0
    plan = result.trajectory
    assert plan.times[0] == 5.0 and plan.q.shape == (51, 4) and plan.u.shape == (50, 4)
    assert np.allclose(plan.q[0], reference.q[0])
    # the command is the valve reference whose first-order lag tau, held over the tick, lands on the
    # plan's velocity at its end (from the state's rates, zero here)
    assert np.allclose(plan.rate[0], 0.0)
    e = np.exp(-0.1 / machine.hydraulics.time_constant)
    assert np.allclose(result.command * (1 - e) + e * plan.rate[0], plan.velocity_at(5.1))
    assert result.flow_use.shape == (50,) and -1e-3 <= result.flow_margin <= 1  # at the limit, to eps
    message = result.actuator_command()
    assert isinstance(message, ActuatorCommand) and message.hold == 0.1 and message.time == 5.0
    assert np.array_equal(message.velocities, result.command)


def test_reset_drops_the_warm_start(machine):
    plugin = OsqpMpc(machine, OsqpMpc.Config(horizon=2.0))
    reference, pressures = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)
    first = plugin.step(0.0, reference.q[0], pressures, reference, 0.0)
    warm = plugin.step(0.1, first.trajectory.sample(0.1), pressures, reference, 0.1)
    plugin.reset()
    cold = plugin.step(0.1, first.trajectory.sample(0.1), pressures, reference, 0.1)
    assert warm.iterations < cold.iterations


def test_limit_margin_scales_flow_and_power(machine):
    plugin = OsqpMpc(machine, OsqpMpc.Config(horizon=2.0, limit_margin=0.8))
    reference, pressures = scenarios.dig_cycle(1), scenarios.digging_load(1)(0.0)
    result = plugin.step(0.0, reference.q[0], pressures, reference, 0.0)
    assert result.ok
    assert 0.79 < max(result.flow_use.max(), result.power_use.max()) <= 0.8 + 1e-3


def test_the_dig_cycle_scenario_lies_inside_the_default_strokes(machine):
    """A reference beyond a stroke end is handled (clipped) but is not what the bench should time."""
    q = scenarios.dig_cycle(1).q
    assert np.all(q[:, 1:] >= machine.length_min) and np.all(q[:, 1:] <= machine.length_max)


def test_the_plan_starts_from_the_states_rates_and_keeps_the_swing_acceleration(machine):
    """A state swinging at 20 deg/s, a reference standing still: the plan brakes at 30 deg/s^2."""
    plugin = OsqpMpc(machine, OsqpMpc.Config(horizon=3.0))
    q = machine.mid_stroke()
    rate = np.array([np.radians(20.0), 0.0, 0.0, 0.0])
    still = Trajectory(np.array([0.0]), q[None, :])
    pressures = scenarios.light_load(100.0)(0.0)
    result = plugin.track(MachineState(time=0.0, q=q, q_rate=rate, pressures=pressures), still, 0.0)
    assert result.ok
    plan = result.trajectory
    assert np.allclose(plan.rate[0], rate)
    change = np.abs(np.diff(plan.rate[:, 0])) / np.diff(plan.times)
    assert change.max() <= np.radians(30.0) * 1.05  # to OSQP's tolerance on the ramp rows
    # braking from 20 deg/s at 30 deg/s^2 takes 0.67 s and 6.7 deg: the plan overshoots that much, no less
    overshoot = np.degrees(plan.q[:, 0].max() - q[0])
    assert overshoot == pytest.approx(20.0**2 / (2 * 30.0), rel=0.1)
