"""The sim with true mounts (``mount_errors``): its scans carry the nominal poses, which are off by the mount
errors; re-posed from the calibration they are right. Known answer: the simulator's true terrain (exact sensors,
``noise_scale: 0``, so what is left is the poses)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.backends.sim.config import SimConfig
from earthcut.backends.sim.true_lidars import BOOM_ANGLE_BIAS_DEG
from earthcut.model.calibration.extrinsics import Extrinsics, load_extrinsics, repose_scan

CALIBRATED = Path(__file__).resolve().parents[1] / "missions" / "calibration" / "calibration_files" / "quick_sim.yaml"


def scans_of(machine, mount_errors: bool):
    site = scenarios.flat_site(x_range=(-15.0, 25.0), y_range=(-20.0, 20.0))
    config = {"camera": {"enabled": False}, "collision_rate": 0.0, "dust_fraction": 0.0, "noise_scale": 0.0,
              "mount_errors": mount_errors}
    b = SimBackend(machine, site, config, seed=2)
    b.start()
    b.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-100.0), swing=0.3))
    b.lidar_scans()
    b.advance(0.1)
    return b, b.lidar_scans()


def heights_off(b: SimBackend, scan, extrinsics: Extrinsics | None, ground: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
    """How far each ground point posed with ``extrinsics`` (None: the scan's own pose) lies above or below the
    true terrain [m], and which points are ground (``ground``, or those within 0.3 m of it: not the machine)."""
    posed = (scan if extrinsics is None else repose_scan(scan, b.machine, extrinsics)).points_site()
    off = posed[:, 2] - b.terrain.sample(posed[:, 0], posed[:, 1])
    ground = np.abs(off) < 0.3 if ground is None else ground
    return off[ground], ground


def test_mount_errors_are_off_by_default_and_the_truth_is_then_nominal(machine):
    assert SimConfig().mount_errors is False
    b, scans = scans_of(machine, False)
    assert b.true_extrinsics.nominal
    for scan in scans:
        off, _ = heights_off(b, scan, None)
        assert np.median(np.abs(off)) < 0.002


def test_with_mount_errors_nominal_poses_are_off_and_calibrated_ones_right(machine):
    b, scans = scans_of(machine, True)
    theta_measured = machine.kinematics.joint_angles(b.state().q)
    theta_true = machine.kinematics.joint_angles(b.true_q)
    assert math.degrees(theta_measured[1] - theta_true[1]) == pytest.approx(BOOM_ANGLE_BIAS_DEG, abs=1e-6)
    assert math.degrees(theta_measured[1] + theta_measured[2] - theta_true[1] - theta_true[2]) == pytest.approx(
        0.0, abs=1e-6)  # the boom IMU's zero error: the stick's pitch is read right
    calibrated = load_extrinsics(CALIBRATED, machine)
    assert {scan.sensor for scan in scans} == {"cabin_lidar", "boom_lidar"}
    for scan in scans:
        true, ground = heights_off(b, scan, b.true_extrinsics)
        assert ground.sum() > 500
        nominal, _ = heights_off(b, scan, None, ground)
        fixed, _ = heights_off(b, scan, calibrated, ground)
        assert np.median(np.abs(true)) < 0.002
        assert np.median(np.abs(nominal)) > 0.03, scan.sensor  # 3-4 cm of mount and half a degree at 5-10 m
        assert np.median(np.abs(fixed)) < 0.005, scan.sensor
