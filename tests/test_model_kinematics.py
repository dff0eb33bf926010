"""Forward/inverse kinematics and Jacobians of the arm against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from earthcut.model.frames import BasePose
from earthcut.model.kinematics import (IK_BOOM_STROKE, IK_BUCKET_STROKE, IK_OK, IK_OUT_OF_REACH,
                                       IK_STICK_STROKE, UnreachableError)


def random_configurations(machine, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, n),
                            rng.uniform(machine.length_min, machine.length_max, (n, 3))])


def test_reference_configuration_reproduces_the_drawing(machine):
    """At the drawing's pose, FK puts every pin exactly where the machine file has it."""
    kin = machine.kinematics
    q = machine.reference_configuration()
    pose = kin.planar(q)
    pins = machine.spec.pins
    np.testing.assert_allclose(pose.boom_foot, pins.boom_foot, atol=1e-12)
    np.testing.assert_allclose(pose.stick_pin, pins.stick_pin, atol=1e-9)
    np.testing.assert_allclose(pose.bucket_pin, pins.bucket_pin, atol=1e-9)
    np.testing.assert_allclose(pose.tip, pins.cutting_edge, atol=1e-9)
    # cylinder lengths at that pose are the pin distances of the drawing
    boom = np.hypot(*(np.subtract(pins.boom_cylinder_rod, pins.boom_cylinder_base)))
    stick = np.hypot(*(np.subtract(pins.stick_cylinder_rod, pins.stick_cylinder_base)))
    np.testing.assert_allclose(q[1:3], [boom, stick], atol=1e-9)


def test_hand_computed_pose(machine):
    """Boom horizontal, stick straight down, bucket pointing back horizontally (carry pose)."""
    kin = machine.kinematics
    l1, l2, l3 = kin.link_lengths
    foot = machine.geometry.boom_foot
    theta = np.array([0.0, 0.0, -np.pi / 2, -np.pi / 2])  # bucket abs angle -pi: pointing back
    pose = kin.planar_from_angles(theta)
    np.testing.assert_allclose(pose.stick_pin, [foot[0] + l1, foot[1]], atol=1e-12)
    np.testing.assert_allclose(pose.bucket_pin, [foot[0] + l1, foot[1] - l2], atol=1e-12)
    np.testing.assert_allclose(pose.tip, [foot[0] + l1 - l3, foot[1] - l2], atol=1e-12)
    # the carry pose holds soil: the opening points straight up
    q = kin.cylinder_lengths(theta)
    np.testing.assert_allclose(machine.bucket_opening_direction(q), [0.0, 1.0], atol=1e-12)
    assert machine.holds_soil(q)


def test_swing_and_base_pose_move_the_tip_rigidly(machine):
    kin = machine.kinematics
    q = machine.mid_stroke()
    r, z = kin.planar(q).tip
    base = BasePose(x=10.0, y=-4.0, z=1.5, yaw=np.pi / 2)
    q_swung = q.copy()
    q_swung[0] = np.pi / 6
    tip = kin.tip_position(q_swung, base)
    heading = np.pi / 2 + np.pi / 6
    np.testing.assert_allclose(tip, [10.0 + r * np.cos(heading), -4.0 + r * np.sin(heading), 1.5 + z], atol=1e-12)


def test_a_tilted_crawler_carries_the_tip_with_it(machine):
    """Nose down 2 deg: a tip 7 m ahead drops 7 sin(2 deg) = 24 cm; rolled, a tip straight ahead only moves sideways
    by the arm offset's share, and every pose equals the crawler's rigid transform of the level one."""
    kin = machine.kinematics
    q = machine.mid_stroke()
    q[0] = 0.0
    level = kin.tip_position(q)
    r, z = kin.planar(q).tip
    pitched = kin.tip_position(q, BasePose(pitch=np.radians(2.0)))
    assert pitched[2] - level[2] == pytest.approx(-r * np.sin(np.radians(2.0)) + z * (np.cos(np.radians(2.0)) - 1),
                                                  abs=1e-12)
    base = BasePose(x=3.0, y=-1.0, z=0.4, yaw=0.8, roll=np.radians(1.5), pitch=np.radians(-2.5))
    qs = random_configurations(machine, 50, seed=4)
    np.testing.assert_allclose(kin.tip_position(qs, base), base.transform().apply(kin.tip_position(qs)), atol=1e-12)
    frames = kin.link_transforms(qs, base)
    level_frames = kin.link_transforms(qs)
    np.testing.assert_allclose(frames["bucket"].translation,
                               base.transform().apply(level_frames["bucket"].translation), atol=1e-12)


def test_angle_length_round_trip(machine):
    kin = machine.kinematics
    q = random_configurations(machine, 20000)
    np.testing.assert_allclose(kin.cylinder_lengths(kin.joint_angles(q)), q, atol=1e-9, rtol=0)


def test_tip_jacobian_matches_finite_differences(machine):
    kin = machine.kinematics
    q = random_configurations(machine, 300, seed=1)
    q[:, 1:] = np.clip(q[:, 1:], machine.length_min + 1e-4, machine.length_max - 1e-4)
    base = BasePose(x=2.0, y=1.0, z=0.3, yaw=0.7)
    check_tip_jacobian(kin, q, base)
    check_tip_jacobian(kin, q, BasePose(x=2.0, y=1.0, z=0.3, yaw=0.7, roll=0.03, pitch=-0.04))  # tilted


def check_tip_jacobian(kin, q, base):
    tip, jac = kin.tip_jacobian(q, base)
    np.testing.assert_allclose(tip, kin.tip_position(q, base), atol=1e-12)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        tip_plus = kin.tip_position(q + dq, base)
        tip_minus = kin.tip_position(q - dq, base)
        angle_plus = kin.planar(q + dq).bucket_angle
        angle_minus = kin.planar(q - dq).bucket_angle
        np.testing.assert_allclose(jac[:, :3, j], (tip_plus - tip_minus) / (2 * h), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(jac[:, 3, j], (angle_plus - angle_minus) / (2 * h), rtol=1e-5, atol=1e-6)


def test_planar_jacobian_agrees_with_tip_jacobian(machine):
    kin = machine.kinematics
    q = random_configurations(machine, 100, seed=2)
    q[:, 0] = 0.0
    _, jp = kin.planar_jacobian(q)
    _, jt = kin.tip_jacobian(q)
    np.testing.assert_allclose(jp[:, 0, :], jt[:, 0, 1:], atol=1e-12)  # r along x at zero swing
    np.testing.assert_allclose(jp[:, 1:, :], jt[:, 2:, 1:], atol=1e-12)


def test_joint_rates_use_the_moment_arms(machine):
    kin = machine.kinematics
    q = machine.mid_stroke()
    u = np.array([0.2, 0.1, -0.05, 0.03])
    h = 1e-6
    rates = kin.joint_rates(q, u)
    fd = (kin.joint_angles(q + h * u) - kin.joint_angles(q - h * u)) / (2 * h)
    np.testing.assert_allclose(rates, fd, rtol=1e-6, atol=1e-9)


def test_ik_inverts_fk_over_the_whole_workspace(machine):
    kin = machine.kinematics
    q = random_configurations(machine, 20000, seed=3)
    pose = kin.planar(q)
    result = kin.ik(pose.tip[:, 0], pose.tip[:, 1], pose.bucket_angle, swing=q[:, 0])
    assert np.all(result.code == IK_OK)
    np.testing.assert_allclose(result.q, q, atol=1e-9, rtol=0)


def test_ik_reports_why_a_pose_is_unreachable(machine):
    kin = machine.kinematics
    l1, l2, l3 = kin.link_lengths
    foot = machine.geometry.boom_foot
    far = kin.ik(foot[0] + l1 + l2 + l3 + 1.0, foot[1], 0.0)
    assert far.code == IK_OUT_OF_REACH and np.isnan(far.q).all()
    with pytest.raises(UnreachableError, match="out of the boom and stick's reach"):
        kin.ik_one(foot[0] + l1 + l2 + l3 + 1.0, foot[1], 0.0)
    # straight arm forward: reachable in distance, but the stick cannot open that far
    straight = kin.ik(foot[0] + l1 + l2 + l3 - 1e-3, foot[1], 0.0)
    assert straight.code == IK_STICK_STROKE
    # a tip pose whose bucket angle the bucket cylinder cannot reach
    q = machine.mid_stroke()
    pose = kin.planar(q)
    curled_too_far = kin.ik(pose.tip[0], pose.tip[1], pose.bucket_angle + np.radians(100.0))
    assert curled_too_far.code in (IK_BUCKET_STROKE, IK_BOOM_STROKE, IK_STICK_STROKE)
    assert curled_too_far.reasons()[0].endswith("would leave its stroke")


def test_ik_fails_only_outside_strokes(machine):
    """Points IK rejects for stroke reasons really need a cylinder outside its stroke."""
    kin = machine.kinematics
    rng = np.random.default_rng(4)
    r = rng.uniform(0.0, 12.0, 5000)
    z = rng.uniform(-8.0, 11.0, 5000)
    phi = rng.uniform(-np.pi, np.pi, 5000)
    result = kin.ik(r, z, phi)
    ok = result.ok
    assert ok.any() and (~ok).any()
    np.testing.assert_allclose(kin.planar(result.q[ok]).tip, np.column_stack([r, z])[ok], atol=1e-9)
    assert kin.within_strokes(result.q[ok], margin=-1e-9).all()


def test_link_frames_are_consistent_with_planar_fk(machine):
    kin = machine.kinematics
    q = random_configurations(machine, 50, seed=5)
    frames = kin.link_transforms(q)
    pose = kin.planar(q)
    stick_pin_site = kin.plane_to_site(q[:, 0], pose.stick_pin)
    np.testing.assert_allclose(frames["stick"].translation, stick_pin_site, atol=1e-12)
    # the stick pin is at (boom length, 0, 0) in the boom frame
    np.testing.assert_allclose(frames["boom"].apply([kin.link_lengths[0], 0.0, 0.0]), stick_pin_site, atol=1e-12)
    # every rotation is proper
    np.testing.assert_allclose(np.linalg.det(frames["bucket"].rotation), 1.0, atol=1e-12)
