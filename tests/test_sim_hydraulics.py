"""Valves, pump, relief, end stops and the pressures that loads cause, in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.backends.sim import demo, scenarios
from earthcut.backends.sim.arm import arm_frame
from earthcut.backends.sim.backend import FAULT_RELIEF, SimBackend
from earthcut.backends.sim.hydraulics_sim import ActuatorModel
from earthcut.model.frames import BasePose
from earthcut.model.messages import ActuatorCommand
from earthcut.model.units import BAR


def backend(machine, **overrides) -> SimBackend:
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(**overrides), seed=0)
    b.start()
    return b


def hold(b: SimBackend, u, seconds: float) -> None:
    """Send the same command every 0.1 s."""
    end = b.now() + seconds
    while b.now() < end - 1e-9:
        b.command(ActuatorCommand(b.now(), np.asarray(u, float), hold=0.2))
        b.advance(0.1)


def test_static_pressures_carry_the_arm_weight(machine):
    """The motor torques PyBullet needs equal a hand computation of the arm's gravity torques."""
    b = backend(machine, repose_rate=0.0)
    q = machine.kinematics.ik_one(7.0, 1.5, math.radians(-90.0))
    b.place_arm(q)
    kin, bodies = machine.kinematics, machine.bodies
    pose = kin.planar(q)
    masses = {"boom": machine.spec.link_masses.boom, "stick": machine.spec.link_masses.stick,
              "bucket": machine.spec.link_masses.bucket}
    com = {}
    for link in masses:
        idx = [i for i, name in enumerate(bodies.links) if name == link]
        vol = np.array([np.prod(2 * bodies.half_extents[i]) for i in idx])
        local = (vol[:, None] * bodies.local.translation[idx]).sum(0) / vol.sum()
        com[link] = kin.link_points(pose, link, local[[0, 2]])
    pivot_r = pose.boom_foot[0]
    torque = sum(-(com[k][0] - pivot_r) * m * 9.81 for k, m in masses.items())  # gravity about the boom foot
    arm = kin.moment_arms_of(q)[0]
    hyd = machine.hydraulics
    expected_head = (-torque / arm + hyd.tank_pressure * hyd.retract_area[1]) / hyd.extend_area[1]
    assert b.true_pressures[1, 0] == pytest.approx(expected_head, rel=1e-3)
    assert b.true_pressures[1, 1] == pytest.approx(hyd.tank_pressure)
    assert 40 * BAR < expected_head < 150 * BAR  # a 30 t machine holds its arm at ~100 bar


def test_pressures_rise_with_cut_depth(machine):
    kin = machine.kinematics
    means = []
    for depth in (0.1, 0.2, 0.3, 0.4):
        b = backend(machine, repose_rate=0.0)
        q0 = kin.ik_one(8.0, -depth, math.radians(-80.0))
        b.place_arm(q0)
        traj = demo.script_trajectory(machine, q0, [demo.Pose(6.0, -depth, math.radians(-100.0), steps=8)])
        tracker = demo.TrajectoryTracker(machine, traj, b.now())
        samples = []
        while b.now() < tracker.end:
            b.command(tracker.command(b.state()))
            b.advance(0.1)
            samples.append(b.true_pressures)
        middle = np.array(samples[len(samples) // 4: 3 * len(samples) // 4])
        means.append(middle[:, 1:, 0].mean(axis=0))  # head sides of boom, stick, bucket
        assert b.soil.bucket > 0.25 * depth
        b.close()
    means = np.array(means)
    assert np.all(np.diff(means, axis=0) > 3 * BAR), means / BAR  # every cylinder, every step deeper
    assert means[-1, 1] - means[0, 1] > 30 * BAR  # the stick, which drags the bucket, feels it most


def test_flow_saturation_slows_every_actuator_alike(machine):
    b = backend(machine)
    b.place_arm(machine.kinematics.ik_one(6.0, 3.0, math.radians(-120.0)))
    hyd = machine.hydraulics
    direction = hyd.velocity_max * np.array([1.0, 1.0, -1.0, -1.0])  # swing, boom up, stick out, bucket open
    demand = direction * (2.0 * hyd.pump_flow_max / hyd.pump_flow(direction))  # twice what the pumps give
    assert np.all(np.abs(demand) < hyd.velocity_max)
    hold(b, demand, 1.6)  # valve lag and swing acceleration settled
    achieved = b.ground_truth().state.q_rate
    assert hyd.pump_flow(achieved) == pytest.approx(hyd.pump_flow_max, rel=0.01)
    np.testing.assert_allclose(achieved / demand, 0.5, rtol=0.01)  # uniform scaling, like a load-sensing pump
    b.close()


def test_power_limit_binds_at_high_pressure(machine):
    hyd = machine.hydraulics
    model = ActuatorModel(machine, 0.01)
    pressures = np.full((4, 2), 300 * BAR)
    q = machine.mid_stroke()
    command = 0.6 * hyd.velocity_max
    for _ in range(100):
        u = model.step(command, q, pressures)
    assert hyd.power(u, pressures) == pytest.approx(hyd.power_max, rel=0.01)
    assert hyd.pump_flow(u) < hyd.pump_flow_max  # power, not flow, is what binds here
    np.testing.assert_allclose(u[1:] / command[1:], model.scale, rtol=1e-4)  # all slowed alike


def test_valve_lag_is_first_order(machine):
    b = backend(machine)
    b.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-90.0)))
    tau = machine.hydraulics.time_constant
    u = np.array([0.0, 0.0, 0.1, 0.0])
    b.command(ActuatorCommand(b.now(), u, hold=1.0))
    b.advance(tau)
    assert b.ground_truth().state.q_rate[2] == pytest.approx(0.1 * (1 - math.exp(-1)), rel=0.08)
    b.advance(0.5)
    assert b.ground_truth().state.q_rate[2] == pytest.approx(0.1, rel=0.01)


def test_stale_command_goes_to_neutral(machine):
    b = backend(machine)
    b.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-90.0)))
    b.command(ActuatorCommand(b.now(), np.array([0.2, 0.1, 0.1, 0.1]), hold=0.2))
    b.advance(0.15)
    assert np.abs(b.ground_truth().state.q_rate).max() > 0.05
    b.advance(0.6)
    assert np.abs(b.ground_truth().state.q_rate).max() < 1e-3  # expired 0.2 s after it was sent


def test_end_stops_hold_the_stroke(machine):
    b = backend(machine)
    b.place_arm(machine.kinematics.ik_one(7.0, 3.0, math.radians(-120.0)))
    hold(b, [0.0, 0.0, 0.0, 0.42], 4.0)  # curl the bucket into its stop
    q = b.ground_truth().state.q
    assert machine.length_max[2] - 2e-3 <= q[3] <= machine.length_max[2] + 1e-3
    hold(b, [0.0, 0.0, 0.0, -0.42], 4.0)
    q = b.ground_truth().state.q
    assert machine.length_min[2] - 1e-3 <= q[3] <= machine.length_min[2] + 2e-3


def test_a_cylinder_pushing_on_bedrock_stalls_at_relief(machine):
    b = backend(machine, bedrock_depth=0.05, repose_rate=0.0)
    q = machine.kinematics.ik_one(7.5, 0.0, math.radians(-90.0))  # edge on the ground, rock 5 cm below
    b.place_arm(q)
    start = b.ground_truth().state.q.copy()
    hold(b, [0.0, -0.1, 0.0, 0.0], 2.0)  # boom down: push the bucket into the rock
    state = b.ground_truth().state
    hyd = machine.hydraulics
    assert state.pressures[1, 1] == pytest.approx(hyd.relief_pressure, rel=0.01)  # rod side at relief
    assert abs(state.q_rate[1]) < 0.01  # stalled
    assert start[1] - state.q[1] < 0.05  # it went barely a few cm before it stalled
    tip = arm_frame(machine.kinematics, b._theta, BasePose()).tip
    assert tip[2] > -0.05 - 0.03  # the rock held (a few cm of contact compliance)
    assert any(f.code == FAULT_RELIEF for f in b.faults())


def test_flow_and_power_stay_within_the_pump_limits_while_digging(machine):
    """The pump never supplies more than its flow and power; a cylinder moves faster than it is
    supplied only when its load overruns it at relief pressure (the port relief opens)."""
    b = SimBackend(machine, scenarios.bank_site(), scenarios.quiet(), seed=0)
    b.start()
    hyd = machine.hydraulics
    tracker = demo.TrajectoryTracker(machine, demo.script_trajectory(
        machine, b.state().q, demo.cycle_waypoints(machine, depth=0.5), speed=2.0), b.now())  # asks for too much
    saturated = overrun = 0
    previous = b.ground_truth().state.pressures
    while b.now() < min(tracker.end, 12.0):
        b.command(tracker.command(b.state()))
        for _ in range(10):
            b.advance(0.01)
            supplied = b.actuators.output
            assert hyd.pump_flow(supplied) <= hyd.pump_flow_max * (1 + 1e-9)
            assert hyd.power(supplied, previous) <= hyd.power_max * (1 + 1e-9)
            saturated += b.actuators.scale < 0.999
            state = b.ground_truth().state
            faster = np.abs(state.q_rate[1:]) > 1.05 * np.abs(supplied[1:]) + 0.01  # (moment arms change in a step)
            for i in np.flatnonzero(faster):
                overrun += 1
                assert state.pressures[i + 1].max() >= 0.99 * hyd.relief_pressure
            previous = state.pressures
    assert saturated > 100  # the limits were reached
    assert overrun < 200  # overrunning is the exception


def test_swing_accelerates_at_the_machine_files_limit(machine):
    """A step command to 50 deg/s: the cabin's *true* angle speeds up at the file's 30 deg/s^2, not faster.

    The acceleration is measured from second differences of the true swing angle over
    0.1 s (independent of the rates the sim reports), while the rate ramps up.
    """
    b = backend(machine, repose_rate=0.0)
    b.place_arm(machine.kinematics.ik_one(6.0, 2.0, math.radians(-110.0)))
    limit = math.radians(machine.spec.swing.max_acceleration)  # 30 deg/s^2 in the file
    target = math.radians(50.0)
    swing = [b.true_q[0]]
    for _ in range(150):  # 1.5 s, the ramp to 50 deg/s takes 1.67 s
        b.command(ActuatorCommand(b.now(), np.array([target, 0.0, 0.0, 0.0]), hold=0.2))
        b.advance(0.01)
        swing.append(b.true_q[0])
    swing = np.array(swing)
    window = 10  # 0.1 s
    accel = (swing[2 * window:] - 2 * swing[window:-window] + swing[:-2 * window]) / (window * 0.01) ** 2
    assert accel.max() <= limit * 1.02  # never faster than the limit
    ramp = accel[20:120]  # after the valve has opened, before the target rate is near
    assert np.all(np.abs(ramp / limit - 1.0) < 0.03)  # and at the limit all along
    b.close()
