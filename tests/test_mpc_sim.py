"""The MPC closed loop on the simulator, from the filtered state: what the planner's references become.

The sim backend with its sensor noise on (swing encoder 2 deg), the joint filter
between its measured state and the MPC, the MPC's command sent every 0.1 s. Judged
on the sim's *true* configuration every 10 ms against the reference. With the
integrator prediction (``actuator_dynamics: false``) the 90 deg swing lags ~30 deg
and overshoots the dump by ~40 deg (the trial that prompted the actuator model).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.joint_filter import JointFilter
from earthcut.model.trajectory import Trajectory
from earthcut.plugins.mpc.osqp_mpc import OsqpMpc

TICK = 0.1
#: the reference stands still this long first: the filter settles from its first noisy measurement
SETTLE = 3.0


def run_on_sim(machine, reference: Trajectory, duration: float, seed: int = 1, **config
               ) -> tuple[np.ndarray, np.ndarray]:
    """True configurations and the reference every 10 ms of a closed-loop run."""
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(noise_scale=1.0, repose_rate=0.0), seed=seed)
    b.start()
    b.place_arm(reference.q[0])
    mpc, estimator = OsqpMpc(machine, OsqpMpc.Config(**config)), JointFilter(machine)
    command = np.zeros(4)
    start = b.now()
    true, wanted = [], []
    for _ in range(int(round(duration / TICK))):
        result = mpc.track(estimator.update(b.state(), command), reference, b.now() - start)
        assert result.ok, result.reason
        command = result.command
        b.command(result.actuator_command())
        for _ in range(10):
            b.advance(0.01)
            true.append(b.true_q)
            wanted.append(reference.sample(b.now() - start))
    b.close()
    return np.array(true), np.array(wanted)


@pytest.fixture(scope="module")
def swing_run(machine):
    """90 deg at the reference rate (30 deg/s: 3 s) with the boom raised 0.3 m meanwhile, then 5 s still."""
    q0 = machine.kinematics.ik_one(6.5, 2.0, math.radians(-110.0))
    q1 = q0 + np.array([math.radians(90.0), 0.3, 0.0, 0.0])
    reference = Trajectory(np.array([0.0, SETTLE, SETTLE + 3.0, SETTLE + 8.0]), np.stack([q0, q0, q1, q1]))
    return (*run_on_sim(machine, reference, SETTLE + 8.0), q1)


def test_swing_stops_at_the_dump_without_overshoot(swing_run):
    true, wanted, target = swing_run
    swing = np.degrees(true[:, 0])
    assert swing.max() - 90.0 <= 5.0  # measured: 1.0 deg, seeds 1-4 0.8-1.6 (integrator prediction: 15-40)
    assert abs(swing[-1] - 90.0) < 1.0  # and stays there (within the filtered encoder's noise)
    assert np.max(np.degrees(wanted[:, 0]) - swing) < 8.0  # lag: the reference starts at 30 deg/s, the
    # swing can only accelerate at 30 deg/s^2 (measured 3.1 deg; integrator 16-32 deg)
    assert abs(true[-1, 1] - target[1]) < 5e-3  # the boom got there too


def test_slow_cut_tracks_the_tip(machine):
    """The tip drawn in along a line 0.3 m above ground at 0.3 m/s, the bucket curling 80 deg (10 s)."""
    kin = machine.kinematics
    radii = np.linspace(8.0, 5.0, 11)
    angles = np.radians(np.linspace(-70.0, -150.0, 11))
    knots = np.array([kin.ik_one(r, 0.3, a) for r, a in zip(radii, angles)])
    times = SETTLE + np.linspace(0.0, 10.0, 11)
    reference = Trajectory(np.concatenate([[0.0], times, [times[-1] + 1.0]]),
                           np.vstack([knots[:1], knots, knots[-1:]]))
    true, wanted = run_on_sim(machine, reference, SETTLE + 11.0)
    moving = slice(int(SETTLE * 100), int((SETTLE + 10.0) * 100))
    tip, tip_wanted = kin.tip_position(true[moving]), kin.tip_position(wanted[moving])
    error = tip - tip_wanted
    rms = np.sqrt(np.mean(np.sum(error**2, axis=1)))
    # measured 4.3 cm (seeds 2-4: 2.0-2.4 cm), nearly all of it sideways: the swing follows its filtered
    # estimate, whose error (0.2-0.4 deg at 10 Hz from a 2 deg encoder) is 2-5 cm at 6-8 m reach
    assert rms < 0.06
    # in the arm plane (what the cut is about) the cylinders keep it to millimetres (measured 5 mm)
    radial = np.hypot(tip[:, 0], tip[:, 1]) - np.hypot(tip_wanted[:, 0], tip_wanted[:, 1])
    assert np.sqrt(np.mean(radial**2 + error[:, 2] ** 2)) < 0.01
