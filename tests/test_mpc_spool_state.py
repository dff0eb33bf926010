"""The MPC starts its valve model from the spools its own commands opened, not from the measured motion.

A cylinder pushed against rock stands still with its spool open; the pump still delivers what the
spool passes, over the relief valve. Judged on the simulator's own valve openings and true
pressures every 10 ms (``SimBackend.actuators.spool``, ``true_pressures``): with the spool state
taken from the measured velocity, osqp demanded 1.17 and ilqr_al 1.13 of the engine power on the
run below (the slope missions' ``face45_sandy`` showed 1.12), with it both stay within 1 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mpc_sim_loop import mpc_on_sim

from earthcut.backends.sim import scenarios as sim_scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.joint_filter import JointFilter
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc.ilqr_al import IlqrAlMpc
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc
from earthcut.plugins.mpc.spool_state import SpoolState

TAU = 0.08


def test_the_spools_follow_the_command_with_the_valves_lag_and_go_neutral_after_the_hold():
    spools = SpoolState(TAU)
    assert spools.at(0.0) is None  # nothing sent yet: the caller measures
    spools.sent(1.0, np.zeros(4), np.array([0.2, 0.1, -0.1, 0.05]), hold=0.1)
    # 40 ms into the hold: 1 - exp(-0.5) of the way to the command (a hand calculation of the lag)
    assert spools.at(1.04) == pytest.approx(np.array([0.2, 0.1, -0.1, 0.05]) * (1 - math.exp(-0.5)))
    # 100 ms after the hold ran out the spools have decayed towards neutral from where the hold left them
    end = np.array([0.2, 0.1, -0.1, 0.05]) * (1 - math.exp(-1.25))
    assert spools.at(1.2) == pytest.approx(end * math.exp(-1.25))
    assert spools.at(0.9) is None and spools.at(1.6) is None  # before the command, or too long after it
    spools.clear()
    assert spools.at(1.04) is None


def test_an_untrustworthy_record_is_dropped():
    spools = SpoolState(TAU)
    spools.sent(0.0, np.zeros(4), np.array([np.nan, 0.0, 0.0, 0.0]), hold=0.1)
    assert spools.at(0.05) is None
    spools.sent(0.0, np.zeros(3), np.zeros(3), hold=0.1)
    assert spools.at(0.05) is None


@pytest.mark.parametrize("plugin", [OsqpMpc, IlqrAlMpc], ids=["osqp", "ilqr_al"])
def test_a_cylinder_stalled_on_rock_does_not_take_more_than_the_engine_gives(machine, plugin):
    """A cut driven 0.8 m down into ground with rock 0.1 m under it: boom and bucket stall at relief."""
    kin, hyd = machine.kinematics, machine.hydraulics
    q0 = kin.ik_one(7.5, 0.3, math.radians(-90.0))
    q1 = kin.ik_one(6.5, -0.5, math.radians(-110.0))
    q2 = kin.ik_one(5.0, -0.5, math.radians(-150.0))
    reference = Trajectory(np.array([0.0, 1.0, 3.0, 6.0]), np.stack([q0, q1, q2, q2]))
    backend = SimBackend(machine, sim_scenarios.flat_site(),
                         sim_scenarios.quiet(noise_scale=1.0, repose_rate=0.0, bedrock_depth=0.1), seed=1)
    backend.start()
    try:
        backend.place_arm(q0)
        power, stalled = [], 0
        for _ in mpc_on_sim(backend, plugin(machine), JointFilter(machine), reference, 50):
            spool, pressures = backend.actuators.spool, np.asarray(backend.true_pressures)
            # what the opened valves pass, at the side each feeds: area x opening x pressure, summed
            supply = np.where(spool >= 0.0, pressures[:, 0], pressures[:, 1])
            area = np.where(spool >= 0.0, hyd.extend_area, hyd.retract_area)
            power.append(float(np.sum(area * np.abs(spool) * supply)) / hyd.power_max)
            rate = np.abs(backend.state().q_rate[1:])
            stalled += bool(np.any((pressures[1:].max(axis=1) > 0.95 * hyd.relief_pressure)
                                   & (np.abs(spool[1:]) > 3.0 * rate + 0.05)))
    finally:
        backend.close()
    assert stalled >= 50  # half a second or more with a cylinder at relief, its spool open and hardly moving
    assert max(power) <= 1.01
