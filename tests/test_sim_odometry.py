"""The simulated crawler reports its pose as a machine knows it: from odometry that slips.

Known answers: a drive with a given slip ends where a hand calculation puts it; the backend's
measured state and scans carry the odometry pose, its truth and PyBullet the slipped one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.crawler import DrivePlan, OdometryError, SlippingDrive
from earthcut.model.frames import BasePose
from earthcut.model.localisation import pose_error


def test_a_straight_drive_that_slips_ends_short_and_off_line():
    plan = DrivePlan.plan(BasePose(), BasePose(4.0, 0.0, 0.0, 0.0), t0=0.0, speed=1.0, turn_rate=1.0)
    drive = SlippingDrive(plan, BasePose(1.0, 2.0, 0.0, math.pi / 2),  # truly elsewhere, turned by 90 deg
                          OdometryError(travel=-0.05, lateral=0.02, heading=math.radians(1.0)))
    end = plan.duration
    assert drive.odometry(end) == BasePose(4.0, 0.0, 0.0, 0.0)
    true = drive.true_pose(end)
    # 4 m * 0.95 along the true heading (+y), 4 m * 0.02 to its left (-x), heading +1 deg
    assert (true.x, true.y) == pytest.approx((1.0 - 0.08, 2.0 + 3.8))
    assert true.yaw == pytest.approx(math.pi / 2 + math.radians(1.0))
    half = drive.true_pose(end / 2)
    assert (half.x, half.y, half.yaw) == pytest.approx((1.0 - 0.04, 2.0 + 1.9, math.pi / 2 + math.radians(0.5)))


def test_the_backend_reports_odometry_and_keeps_the_slipped_truth(machine):
    config = scenarios.quiet(noise_scale=1.0, odometry={"travel_error": 0.05, "lateral_error": 0.03,
                                                        "heading_error": 1.0})
    config["lidars"] = {"boom_lidar": {"enabled": False}}
    b = SimBackend(machine, scenarios.flat_site(x_range=(-10, 20), y_range=(-10, 10)), config, seed=3)
    b.start()
    target = BasePose(0.0, 2.0, 0.0, 0.0)  # sideways, as between the paper's base locations
    b.drive_base(target)
    b.advance(60.0)
    state, truth = b.state(), b.true_state()
    assert not state.moving_base
    assert pose_error(state.base, target) == pytest.approx((0.0, 0.0), abs=1e-9)  # it believes it arrived
    distance, heading = pose_error(truth.base, target)
    assert 0.005 < distance < 0.4 and 1e-4 < heading < math.radians(4.0)  # but slipped
    # the arm and the sensors moved with the true crawler; the scans are posed from odometry
    frame = b.world.client.getLinkState(b.world.robot, b.world.link_index["cabin_lidar"], computeForwardKinematics=True)
    np.testing.assert_allclose(frame[4], machine.sensor_transform("cabin_lidar", b.true_q, truth.base).translation,
                               atol=1e-4)
    scans = [s for s in b.lidar_scans() if s.sensor == "cabin_lidar"]
    assert scans and scans[-1].base == state.base


def test_exact_sensors_drive_exactly(machine):
    b = SimBackend(machine, scenarios.flat_site(x_range=(-10, 20), y_range=(-10, 10)), scenarios.quiet(), seed=3)
    b.start()
    b.drive_base(BasePose(0.0, 2.0, 0.0, 0.0))
    b.advance(60.0)
    assert pose_error(b.true_state().base, b.state().base) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_slip_is_drawn_per_drive_with_the_configured_spread():
    rng = np.random.default_rng(0)
    errors = [OdometryError.draw(rng, 0.03, 0.02, math.radians(0.5)) for _ in range(4000)]
    spread = np.std([[e.travel, e.lateral, e.heading] for e in errors], axis=0)
    np.testing.assert_allclose(spread, [0.03, 0.02, math.radians(0.5)], rtol=0.05)


def _inclined_site(slope_x: float, slope_y: float):
    from earthcut.backends.base import SiteSetup
    from earthcut.model.grid import GridSpec

    grid = GridSpec.covering((-8.0, 14.0), (-8.0, 8.0), 0.05)
    xs, ys = grid.centres()
    return SiteSetup(grid=grid, initial_heights=slope_x * xs + slope_y * ys, start=BasePose(), dump_site=(0, 6, 0))


def test_a_crawler_on_sloping_ground_is_tilted_and_every_pose_follows(machine):
    """Ground rising 4 % ahead and falling 2 % to the left: the crawler sits nose up atan(0.04) = 2.29 deg and
    left side down; the cabin IMU measures it; the sim's own bucket, PyBullet's links and the LiDAR's points all
    agree with the model's poses on the tilted base, and the points land on the ground only with the tilt."""
    config = scenarios.quiet(noise_scale=1.0, repose_rate=0.0)
    config["lidars"] = {"boom_lidar": {"enabled": False}}
    b = SimBackend(machine, _inclined_site(0.04, -0.02), config, seed=1)
    b.start()
    true, measured = b.true_state().base, b.state().base
    assert true.pitch == pytest.approx(-math.atan(0.04), abs=1e-6)
    assert true.roll == pytest.approx(-math.atan(0.02 * math.cos(true.pitch)), abs=1e-6)
    assert abs(measured.pitch - true.pitch) < math.radians(0.05) and abs(measured.roll - true.roll) < math.radians(0.05)
    q = b.true_q
    np.testing.assert_allclose(b._frame.tip, machine.kinematics.tip_position(q, true), atol=1e-9)  # the sim's bucket
    frame = b.world.client.getLinkState(b.world.robot, b.world.link_index["cabin_lidar"], computeForwardKinematics=True)
    np.testing.assert_allclose(frame[4], machine.sensor_transform("cabin_lidar", q, true).translation, atol=1e-4)
    b.advance(0.5)
    scan = next(s for s in b.lidar_scans() if s.sensor == "cabin_lidar")
    points = scan.points_site()
    far = np.hypot(points[:, 0], points[:, 1]) > 6.0  # ground well away from the machine
    ground = 0.04 * points[far, 0] - 0.02 * points[far, 1]
    assert np.median(np.abs(points[far, 2] - ground)) < 0.03
    level = dataclasses.replace(scan.base, roll=0.0, pitch=0.0)  # the same scan posed as if the crawler were level
    untilted = machine.sensor_transform("cabin_lidar", scan.q, level).apply(scan.points)[far]
    assert np.median(np.abs(untilted[:, 2] - (0.04 * untilted[:, 0] - 0.02 * untilted[:, 1]))) > 0.1


def test_the_crawler_settles_again_where_a_drive_ends(machine):
    b = SimBackend(machine, _inclined_site(0.0, 0.0), scenarios.quiet(), seed=0)
    b.start()
    assert b.true_state().base.level or abs(b.true_state().base.pitch) < 1e-12
    b.terrain.heights[:] += 0.05 * (b.terrain.grid.centres()[0] - 4.0).clip(min=0.0)  # a rise from x = 4 m
    b.drive_base(BasePose(5.0, 0.0, 0.05, 0.0))
    b.advance(30.0)
    pitch = b.true_state().base.pitch
    assert -math.atan(0.05) < pitch < -math.radians(0.5)  # part of the footprint on the rise: nose up, less than it
