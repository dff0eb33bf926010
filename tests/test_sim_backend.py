"""The simulator behind the backend protocol: registration, config, determinism, time, driving, safety."""

from __future__ import annotations

import math
from importlib.metadata import entry_points

import numpy as np
import pytest
from pydantic import ValidationError

from earthcut.backends.base import Backend
from earthcut.backends.sim import demo, scenarios
from earthcut.backends.sim.arm import arm_frame, lengths_and_arms
from earthcut.backends.sim.backend import FAULT_BODY_CONTACT, FAULT_ESTOP, SimBackend
from earthcut.backends.sim.config import SimConfig
from earthcut.model.frames import BasePose
from earthcut.model.messages import ActuatorCommand, FaultSeverity


def test_registered_as_the_sim_backend():
    (point,) = [e for e in entry_points(group="earthcut.backends") if e.name == "sim"]
    cls = point.load()
    assert cls is SimBackend and issubclass(cls, Backend) and cls.name == "sim" and cls.Config is SimConfig


def test_config_defaults_presets_and_validation():
    config = SimConfig()
    assert config.control_rate == 100.0 and config.terrain_cell == 0.05 and config.soil == "loam"
    assert config.soil_parameters().cohesion_kpa == 20.0
    tuned = SimConfig.model_validate({"soil": "sandy_loam", "repose_angle": 30, "bedrock_depth": 1.2,
                                      "lidars": {"boom_lidar": {"beams": 64}}})
    assert tuned.soil_parameters().repose_deg == pytest.approx(30.0) and tuned.lidars["boom_lidar"].beams == 64
    custom = SimConfig.model_validate({"soil": {"unit_weight_kn": 17, "cohesion_kpa": 0, "friction_deg": 38,
                                                "wall_friction_deg": 25, "adhesion_kpa": 0, "repose_deg": 34,
                                                "cut_face_deg": 40}})
    assert custom.soil_parameters().friction_deg == 38
    for bad in ({"soil": "peat"}, {"lidar": {}}, {"lidars": {"roof_lidar": {}}}, {"terrain_cell": 0.0}):
        with pytest.raises(ValidationError):
            SimConfig.model_validate(bad)


def test_arm_frame_matches_the_model(machine):
    kin = machine.kinematics
    rng = np.random.default_rng(0)
    base = BasePose(1.0, -2.0, 0.3, 0.7)
    for _ in range(20):
        q = np.concatenate([[rng.uniform(-3, 3)], rng.uniform(machine.length_min, machine.length_max)])
        theta = kin.joint_angles(q)
        frame = arm_frame(kin, theta, base)
        np.testing.assert_allclose(frame.q, q, atol=1e-9)
        np.testing.assert_allclose(frame.arms, kin.moment_arms_of(q), rtol=1e-6)
        np.testing.assert_allclose(frame.tip, kin.tip_position(q, base), atol=1e-9)
        assert frame.opening_up == pytest.approx(machine.bucket_opening_direction(q)[1])
        rates = rng.normal(size=4)
        _, jac = kin.tip_jacobian(q, base)
        q_rate = np.concatenate([rates[:1], rates[1:] * frame.arms])
        np.testing.assert_allclose(frame.tip_velocity(rates), jac[:3] @ q_rate, atol=1e-9)
        # a force at the tip: joint torques are the transposed joint-angle Jacobian times it (virtual work)
        force = rng.normal(size=3) * 1e4
        angle_jac = jac[:3] * np.concatenate([[1.0], frame.arms])  # d tip / d theta
        np.testing.assert_allclose(frame.joint_torques(force), angle_jac.T @ force, rtol=1e-6, atol=1e-6)
        local = rng.normal(size=2)
        expected = kin.plane_to_site(q[0], kin.link_points(kin.planar(q), "bucket", local), base)
        np.testing.assert_allclose(frame.bucket_point(local), expected, atol=1e-9)
    q_extra, arms, measured = lengths_and_arms(kin, theta, theta + 0.01)
    np.testing.assert_allclose(q_extra, kin.cylinder_lengths(theta), atol=1e-12)
    np.testing.assert_allclose(arms, kin.moment_arms(theta), rtol=1e-6)
    np.testing.assert_allclose(measured[0], kin.cylinder_lengths(theta + 0.01), atol=1e-12)


def run_script(machine, seed: int, seconds: float = 2.5, **overrides):
    config = {"collision_rate": 10.0}
    config.update(overrides)
    b = SimBackend(machine, scenarios.bank_site(), config, seed=seed)
    b.start()
    q0 = b.state().q
    waypoints = demo.cycle_waypoints(machine, depth=0.3)
    tracker = demo.TrajectoryTracker(machine, demo.script_trajectory(machine, q0, waypoints), b.now())
    states, scans = [], []
    while b.now() < seconds - 1e-9:
        state = b.state()
        b.command(tracker.command(state))
        b.advance(0.1)
        states.append(b.state())
        scans.extend(b.lidar_scans())
    pair = b.capture_stereo()
    return b, states, scans, pair


def test_two_runs_with_the_same_seed_are_identical(machine):
    a, states_a, scans_a, pair_a = run_script(machine, seed=11)
    b, states_b, scans_b, pair_b = run_script(machine, seed=11)
    assert len(scans_a) == len(scans_b) == 2 * 25  # two LiDARs at 10 Hz for 2.5 s
    for sa, sb in zip(states_a, states_b):
        assert np.array_equal(sa.q, sb.q) and np.array_equal(sa.pressures, sb.pressures)
    for sa, sb in zip(scans_a, scans_b):
        assert sa.sensor == sb.sensor and sa.time == sb.time and np.array_equal(sa.points, sb.points)
    assert np.array_equal(a.ground_truth().heights, b.ground_truth().heights)
    assert np.array_equal(pair_a.left, pair_b.left) and np.array_equal(pair_a.right, pair_b.right)
    c, states_c, scans_c, _ = run_script(machine, seed=12, seconds=0.5)
    assert not np.array_equal(states_c[-1].q, states_a[4].q)  # another seed: other sensor noise
    assert a.soil.bucket > 0.1  # the script really dug


def test_measured_state_has_the_machine_files_noise(machine):
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(noise_scale=1.0), seed=2)
    b.start()
    errors = []
    for _ in range(300):
        b.advance(0.01)
        errors.append(b.state().q - b.ground_truth().state.q)
    errors = np.array(errors)
    # the swing encoder at rest: a fixed error (its once-per-turn nonlinearity, at most 0.25 deg, and half its
    # 0.088 deg step) that does not average out, and a little noise (0.02 deg) on top
    swing = np.degrees(errors[:, 0])
    assert np.abs(swing).max() <= 0.25 + 0.088 / 2 + 4 * 0.02
    assert swing.std() < 0.06
    assert 1e-4 < errors[:, 1:].std(axis=0).max() < 5e-3  # cylinder lengths from 0.1 deg IMUs: millimetres
    assert np.abs(b.state().pressures - b.ground_truth().state.pressures).max() < 10e5


def test_time_advances_in_control_steps(machine):
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(), seed=0)
    with pytest.raises(RuntimeError):
        b.advance(0.1)
    b.start()
    for _ in range(7):
        b.advance(0.1)
    assert b.now() == pytest.approx(0.7, abs=1e-12)
    b.advance(0.004)  # less than half a step: nothing
    assert b.now() == pytest.approx(0.7, abs=1e-12)
    b.command(ActuatorCommand(b.now(), np.array([0.2, 0.0, 0.1, 0.0]), hold=5.0))
    b.advance(0.3)
    assert np.abs(b.ground_truth().state.q_rate).max() > 0.05
    b.stop()
    b.stop()  # idempotent
    b.advance(0.5)
    assert np.abs(b.ground_truth().state.q_rate).max() < 1e-3  # stopped: neutral, though the command still held


def test_driving_between_base_locations_takes_realistic_time(machine):
    b = SimBackend(machine, scenarios.flat_site(x_range=(-10, 20), y_range=(-10, 10)), scenarios.quiet(), seed=0)
    b.start()
    target = BasePose(6.0, 0.0, 0.0, math.radians(30.0))
    b.drive_base(target)
    assert b.state().moving_base  # from the call on, before the next step: a tree ticking now sees it
    spec = machine.spec.undercarriage
    expected = 6.0 / spec.drive_speed + math.radians(30.0) / math.radians(spec.turn_rate)
    b.advance(3.0)
    assert b.state().moving_base and 0.3 < b.state().base.x < 6.0
    b.advance(expected - 3.5)
    assert b.state().moving_base  # still turning to the target heading
    b.advance(1.0)
    state = b.state()
    assert not state.moving_base
    assert (state.base.x, state.base.y, state.base.yaw) == pytest.approx((6.0, 0.0, math.radians(30.0)))
    frame = b.world.client.getLinkState(b.world.robot, b.world.link_index["cabin_lidar"], computeForwardKinematics=True)
    np.testing.assert_allclose(frame[4], machine.sensor_transform("cabin_lidar", b.true_q, state.base).translation,
                               atol=1e-4)  # PyBullet's machine moved with it


def test_estop_is_latched(machine):
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(), seed=0)
    b.start()
    b.command(ActuatorCommand(b.now(), np.array([0.3, 0.1, 0.0, 0.0]), hold=5.0))
    b.advance(0.3)
    b.estop("test")
    b.advance(0.5)
    assert np.abs(b.ground_truth().state.q_rate).max() < 1e-3
    b.command(ActuatorCommand(b.now(), np.array([0.3, 0.1, 0.0, 0.0]), hold=5.0))  # ignored
    b.advance(0.5)
    assert np.abs(b.ground_truth().state.q_rate).max() < 1e-3
    (fault,) = b.faults()
    assert fault.code == FAULT_ESTOP and fault.severity == FaultSeverity.STOP and "test" in fault.message


def test_the_collision_ground_mirrors_the_terrain(machine):
    b = SimBackend(machine, scenarios.bank_site(), scenarios.quiet(collision_rate=10.0), seed=0)
    b.start()
    rng = np.random.default_rng(0)
    points = rng.uniform([-11.0, 2.0], [11.5, 11.0], (30, 2)) * [1.0, rng.choice([-1.0, 1.0])]
    for x, y in points:  # in the window around the machine, beside the arm (the ray test would hit it)
        expected = float(b.terrain.sample(np.array([x]), np.array([y]))[0])
        assert b.collision.height_at(x, y) == pytest.approx(expected, abs=0.03)


def test_boom_in_the_ground_stops_the_machine(machine):
    b = SimBackend(machine, scenarios.flat_site(), scenarios.quiet(collision_rate=10.0), seed=0)
    b.start()
    b.place_arm(machine.kinematics.ik_one(4.0, -4.0, math.radians(-120.0)))  # boom tip down to the ground
    b.advance(0.2)
    codes = [f.code for f in b.faults()]
    assert FAULT_BODY_CONTACT in codes
    b.command(ActuatorCommand(b.now(), np.array([0.0, 0.2, 0.0, 0.0]), hold=1.0))
    b.advance(0.3)
    assert np.abs(b.ground_truth().state.q_rate).max() < 1e-3  # stopped and latched


def test_soil_volume_is_conserved_through_dig_carry_dump_cycles(machine):
    b = SimBackend(machine, scenarios.bank_site(), scenarios.quiet(), seed=0)
    b.start()
    start = b.soil_volume()
    before = b.ground_truth().heights
    figures = demo.run_cycles(b, 45.0)
    end = b.soil_volume()
    assert end["total"] == pytest.approx(start["total"], abs=1e-9 * max(1.0, start["total"]))
    assert figures["cycles_started"] >= 2 and figures["mean_peak_bucket_fill_m3"] > 0.9
    change = b.ground_truth().heights - before
    xs, ys = b.terrain.grid.centres()
    dumped = change > 0.05
    assert dumped.any()
    dump_x, dump_y, _ = b.site.dump_site
    assert np.all(np.hypot(xs[dumped] - dump_x, ys[dumped] - dump_y) < 4.0)  # the pile is at the dump site
    dug = change < -0.05
    assert np.all((xs[dug] > 4.5) & (xs[dug] < 9.0) & (np.abs(ys[dug]) < 1.2))  # the cut is where the bucket went


def test_demo_saves_before_and_after_height_maps(tmp_path, capsys):
    assert demo.main(["--out", str(tmp_path), "--duration", "8", "--no-sensors"]) == 0
    for name in ("before", "after", "difference"):
        image = tmp_path / f"{name}.png"
        assert image.stat().st_size > 10_000
    printed = capsys.readouterr().out
    assert '"volume_lowered_m3"' in printed and '"real_time_factor"' in printed
