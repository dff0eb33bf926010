"""The MPC in closed loop with the machine model as plant (``plugins/mpc/plant.py``).

The plant has the simulator's actuator chain (valve lag, pump saturation, swing
acceleration). A reference allocated about twice as fast as the pumps allow, with
pressures that build up while digging: what the MPC's commands open the valves to
must keep flow and power within 1.5 % of their limits (pressures are held constant
over the horizon, so the pressure rise within a tick is the slack: ~1 %, see
docs/mpc.md), the constraint-free baseline must exceed them. Strokes must hold when
the reference leaves them, a start outside a stroke must move back in, and a
feasible reference must be tracked exactly once the actuators have caught up with
its velocity steps (which no valve and no cabin can follow instantly).
"""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.baseline import UnconstrainedTracker
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.plant import closed_loop
from earthcut.plugins.mpc.result import MpcNote

TICKS = 300


@pytest.fixture(scope="module")
def dig_runs(machine):
    reference, load = scenarios.dig_cycle(2), scenarios.digging_load(2)
    mpc = closed_loop(OsqpMpc(machine), reference, load, TICKS)
    baseline = closed_loop(UnconstrainedTracker(machine), reference, load, TICKS)
    return mpc, baseline


def test_mpc_keeps_flow_and_power_within_one_percent(dig_runs):
    mpc, _ = dig_runs
    assert mpc.ok.all()
    # both limits are really reached: the test would notice a controller that just went slow
    assert mpc.flow_ratio.max() > 0.99 and mpc.power_ratio.max() > 0.99
    assert mpc.max_violation_ratio <= 0.015  # measured 0.0105 (power, from the pressure ramp)
    assert mpc.velocity_ratio.max() <= 1.0 + 1e-3


def test_baseline_exceeds_flow_and_power(dig_runs):
    _, baseline = dig_runs
    assert baseline.flow_ratio.max() > 1.5
    assert baseline.power_ratio.max() > 1.5
    assert baseline.max_violation_ratio > 0.5


def test_mpc_catches_up_once_the_reference_stops(dig_runs):
    mpc, _ = dig_runs
    assert mpc.tracking_error[-1].max() < 1e-3


def test_feasible_reference_is_tracked_exactly(machine):
    """Velocity steps at 0, 6 and 12 s (9 deg/s of swing from rest): the swing needs 0.3 s at 30 deg/s^2
    to catch up, ``v^2 / 2a`` = 1.4 deg behind; between the steps the error vanishes."""
    swing_lag = np.radians(0.3 * 30.0) ** 2 / (2 * np.radians(30.0))
    for cost_space in ("tip", "configuration"):
        plugin = OsqpMpc(machine, OsqpMpc.Config(cost_space=cost_space))
        log = closed_loop(plugin, scenarios.gentle_motion(machine), scenarios.light_load(100.0), 150)
        assert log.ok.all()
        assert log.flow_ratio.max() < 0.9 and log.power_ratio.max() < 0.9
        error = log.tracking_error
        assert error[:, 0].max() < 1.1 * swing_lag  # the MPC starts early where the reference lets it
        t = np.append(log.tick_times, 15.0)
        steady = ((t > 1.5) & (t < 5.0)) | ((t > 7.5) & (t < 11.0)) | (t > 13.5)
        assert error[steady, 0].max() < 5e-3, cost_space  # rad (tip space: 5e-6)
        assert error[steady, 1:].max() < 2e-3, cost_space  # m (tip space: 0.5 mm)


def test_strokes_hold_when_the_reference_leaves_them(machine):
    mid = machine.mid_stroke()
    beyond = np.array([0.3, machine.length_max[0] + 0.2, machine.length_min[1] - 0.2, machine.length_max[2] + 0.1])
    reference = Trajectory(np.array([0.0, 6.0, 10.0]), np.stack([mid, beyond, beyond]))
    plugin = OsqpMpc(machine)
    log = closed_loop(plugin, reference, scenarios.light_load(150.0), 100)
    assert log.ok.all()
    assert log.stroke_excess <= 1e-9
    # and it goes right up to the ends, as the (clipped) reference does
    assert np.abs(log.q[-1, 1:] - machine.kinematics.clip_to_strokes(beyond)[1:]).max() < 1e-3
    assert log.max_violation_ratio <= 0.015
    result = plugin.step(10.0, log.q[-1], scenarios.light_load(150.0)(10.0), reference, 10.0)
    assert MpcNote.REFERENCE_OUTSIDE_STROKE in result.notes


def test_start_outside_the_stroke_moves_back_in(machine):
    q0 = machine.mid_stroke()
    q0[1] = machine.length_min[0] - 0.03  # boom 3 cm short
    q0[3] = machine.length_max[2] + 0.02  # bucket 2 cm beyond
    plugin = OsqpMpc(machine)
    first = plugin.step(0.0, q0, scenarios.light_load(150.0)(0.0), scenarios.gentle_motion(machine), 0.0)
    assert first.ok and MpcNote.START_OUTSIDE_STROKE in first.notes
    log = closed_loop(plugin, scenarios.gentle_motion(machine), scenarios.light_load(150.0), 30, q0=q0)
    assert log.ok.all()
    boom, bucket = log.sub_q[:, 1], log.sub_q[:, 3]
    assert boom.min() >= q0[1] - 1e-9 and bucket.max() <= q0[3] + 1e-9  # never farther out
    inside = machine.kinematics.within_strokes(log.q)
    assert inside[5:].all()  # back within half a second, and stays
    assert log.max_violation_ratio <= 0.015
