"""The odometry correction: composition, inverse, and what it does to poses and scans (hand calculations)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from earthcut.model.frames import BasePose, Transform
from earthcut.model.localisation import BaseCorrection, pose_error
from earthcut.model.messages import LidarScan


def test_a_correction_takes_odometry_onto_the_truth_and_back():
    odometry = BasePose(3.0, 4.0, 0.1, 0.5, roll=0.01, pitch=-0.02)
    truth = BasePose(3.2, 3.9, 0.12, 0.53)
    c = BaseCorrection.between(odometry, truth)
    corrected = c.pose(odometry)
    assert (corrected.x, corrected.y, corrected.z, corrected.yaw) == pytest.approx((3.2, 3.9, 0.12, 0.53))
    assert (corrected.roll, corrected.pitch) == (0.01, -0.02)  # the IMU's tilt is kept
    back = c.inverse().pose(corrected)
    assert pose_error(back, odometry) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_a_rotation_turns_the_pose_about_the_site_origin():
    c = BaseCorrection(dyaw=math.pi / 2)
    p = c.pose(BasePose(2.0, 0.0, 0.0, 0.0))
    assert (p.x, p.y, p.yaw) == pytest.approx((0.0, 2.0, math.pi / 2))


def test_corrections_compose_in_the_order_they_were_measured():
    first = BaseCorrection(0.3, -0.1, 0.0, 0.02)
    second = BaseCorrection(-0.05, 0.2, 0.01, -0.01)
    p = BasePose(5.0, 1.0, 0.0, 1.0)
    assert pose_error(first.then(second).pose(p), second.pose(first.pose(p))) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_a_scan_is_reposed_and_its_points_follow_the_crawler():
    odometry = BasePose(1.0, 1.0, 0.0, 0.2)
    truth = BasePose(1.1, 0.9, 0.0, 0.25)
    mount = Transform.from_xyz_rpy([0.5, 0.0, 2.0], [0.0, 0.3, 0.0])
    points = np.array([[5.0, 0.0, 0.0], [4.0, 1.0, -0.5]])
    scan = LidarScan("cabin_lidar", 1.0, points, odometry.transform() @ mount, np.zeros(4), odometry)
    fixed = BaseCorrection.between(odometry, truth).scan(scan)
    np.testing.assert_allclose(fixed.points_site(), (truth.transform() @ mount).apply(points), atol=1e-12)
    assert fixed.base.x == pytest.approx(1.1) and fixed.points is scan.points
    assert BaseCorrection().scan(scan) is scan
