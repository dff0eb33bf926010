"""The joint-state Kalman filter: against the simulator's true state and synthetic data of known truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.model.frames import BasePose
from earthcut.model.joint_filter import JointFilter, JointFilterConfig
from earthcut.model.messages import ActuatorCommand, MachineState

TICK = 0.1


def swing_command(t: float) -> np.ndarray:
    """30 deg/s one way for 3 s, the other way for 3 s, with a slow boom motion throughout."""
    swing = math.radians(30.0) * (1.0 if 1.0 <= t < 4.0 else -1.0 if 4.0 <= t < 7.0 else 0.0)
    return np.array([swing, 0.05 * math.sin(t), 0.0, 0.0])


@pytest.fixture(scope="module")
def sim_run(machine):
    """12 s of the sim with its sensor noise on, filtered at the 10 Hz tick with the command in force."""
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(noise_scale=1.0, repose_rate=0.0), seed=3)
    b.start()
    b.place_arm(machine.kinematics.ik_one(6.0, 2.0, math.radians(-110.0)))
    f = JointFilter(machine)
    command = np.zeros(4)
    raw, filtered, true, true_rate = [], [], [], []
    for k in range(120):
        measured = b.state()
        estimate = f.update(measured, command)
        raw.append(measured.q)
        filtered.append(estimate.q)
        truth = b.ground_truth().state
        true.append(truth.q)
        true_rate.append(truth.q_rate)
        command = swing_command(k * TICK)
        b.command(ActuatorCommand(b.now(), command, hold=0.2))
        b.advance(TICK)
    b.close()
    settled = slice(10, None)  # after the first second
    return tuple(np.array(a)[settled] for a in (raw, filtered, true, true_rate))


def rms(error: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(error**2, axis=0))


def test_filtered_swing_is_several_times_closer_to_the_truth(sim_run):
    raw, filtered, true, _ = sim_run
    raw_rms, filtered_rms = rms(raw - true), rms(filtered - true)
    # the swing encoder's error is mostly repeatable (the once-per-turn nonlinearity, 0.25 deg, and its 0.088 deg
    # step): no filter takes it out, and the filter must not add to it (lag, overshoot) while the cabin swings
    bound = math.radians(0.25 + 0.088 / 2 + 3 * 0.02)
    assert np.abs(raw - true)[:, 0].max() < bound
    assert filtered_rms[0] < raw_rms[0] + math.radians(0.1)
    assert np.abs(filtered - true)[:, 0].max() < bound + math.radians(0.3)
    assert np.all(filtered_rms[1:] < raw_rms[1:] / 2)  # cylinders (IMU noise through the moment arms)


def test_filter_lag_is_small(sim_run):
    """Lag: the least-squares time shift of the filtered swing behind the truth while it moves at 30 deg/s."""
    _, filtered, true, true_rate = sim_run
    error, rate = (filtered - true)[:, 0], true_rate[:, 0]
    lag = -float(error @ rate) / float(rate @ rate)
    assert abs(lag) < 0.03  # s; measured: 0.010 s (0.3 deg at 30 deg/s)


def test_measurement_noise_comes_from_the_machine_file(machine):
    q = machine.kinematics.ik_one(7.0, 1.0, math.radians(-90.0))
    f = JointFilter(machine)
    variance = f.measurement_noise(q)
    # hand calculation: d(length)/d(theta) by central differences of the model's cylinder lengths
    theta = machine.kinematics.joint_angles(q)
    eps = 1e-6
    arms = np.array([(machine.kinematics.cylinder_lengths(theta + eps * e)[i + 1]
                      - machine.kinematics.cylinder_lengths(theta - eps * e)[i + 1]) / (2 * eps)
                     for i, e in enumerate(np.eye(4)[1:])])
    pitch = math.radians(0.1)  # every IMU of hx300: 0.1 deg; a joint angle differences two of them
    encoder = math.radians(math.sqrt(0.02**2 + 0.088**2 / 12 + 0.25**2 / 2))  # the file's swing encoder, 1 sigma
    expected = np.concatenate([[encoder], np.abs(arms) * math.sqrt(2.0) * pitch])
    np.testing.assert_allclose(np.sqrt(variance[:, 0]), expected, rtol=1e-4)
    assert np.all(np.sqrt(variance[:, 1]) > 0)


def synthetic(machine, rate_noise, accel_noise=None, seed=1, steps=300):
    """Constant rates from mid stroke, measured with the filter's nominal noise (independent draws)."""
    rng = np.random.default_rng(seed)
    rate = np.array([0.2, 0.02, -0.03, 0.01])
    q0 = machine.mid_stroke() - 0.5 * steps * TICK * rate
    f = JointFilter(machine, JointFilterConfig.from_machine(machine, rate_noise=rate_noise,
                                                               accel_noise=accel_noise))
    errors = []
    for k in range(steps):
        q_true = q0 + k * TICK * rate
        sigma = np.sqrt(f.measurement_noise(q_true))
        sigma[:, 1] = np.where(np.isfinite(sigma[:, 1]), sigma[:, 1], 0.0)
        measured = MachineState(time=k * TICK, q=q_true + sigma[:, 0] * rng.standard_normal(4),
                                q_rate=rate + sigma[:, 1] * rng.standard_normal(4), pressures=np.zeros((4, 2)))
        estimate = f.update(measured)
        errors.append(np.stack([estimate.q - q_true, estimate.q_rate - rate], axis=-1))
    return f, np.array(errors)


def test_constant_rates_are_estimated_without_rate_sensors(machine):
    """Positions only (and a process noise for smooth motion): the rates come out of the positions,
    the positions settle well inside the measurement noise."""
    f, errors = synthetic(machine, rate_noise=None, accel_noise=(0.02, 0.005, 0.005, 0.005))
    late = errors[150:]
    position_noise = np.sqrt(f.measurement_noise(machine.mid_stroke())[:, 0])
    assert np.all(rms(late[:, :, 0]) < 0.7 * position_noise)
    assert abs(late[:, 0, 1].mean()) < 0.01  # swing rate unbiased to 0.6 deg/s


def test_reported_uncertainty_matches_the_errors(machine):
    """The filter's own 1-sigma agrees with its actual errors against the known truth (within 40 %)."""
    f, errors = synthetic(machine, rate_noise=(math.radians(0.2), 0.002, 0.002, 0.002))
    ratio = rms(errors[100:, :, 0]) / f.std[:, 0]
    assert np.all((ratio > 0.6) & (ratio < 1.4)), ratio


def test_other_fields_pass_through_and_reset_starts_afresh(machine):
    f = JointFilter(machine)
    q = machine.mid_stroke()
    first = MachineState(time=1.0, q=q, q_rate=np.zeros(4), pressures=np.full((4, 2), 5e6),
                         base=BasePose(x=2.0), moving_base=True)
    out = f.update(first)
    assert out.time == 1.0 and out.base == first.base and out.moving_base
    assert np.array_equal(out.pressures, first.pressures) and np.allclose(out.q, q)
    moved = dataclasses.replace(first, time=1.1, q=q + 0.1)
    assert np.all(np.abs(f.update(moved).q - q) < 0.1)  # filtered: not all the way
    again = f.update(moved)  # the same state again is not folded in twice
    assert np.array_equal(again.q, f.update(moved).q)
    f.reset()
    assert np.allclose(f.update(moved).q, q + 0.1)  # afresh: the measurement itself
